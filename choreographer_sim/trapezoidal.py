"""Astrobee's baseline trapezoidal planner (planner_trapezoidal), ROS-free.

Obstacle-unaware: each leg between consecutive requested poses is flown as straight-line
translation and a single-axis rotation, each a trapezoidal velocity profile (accelerate at the
limit, cruise at most at the speed limit, decelerate), both stretched to the same duration (the
flight code's "FairRamp"), so the robot starts and stops at rest. With ``faceforward`` and a leg
longer than ``faceforward_shim`` the leg becomes three: rotate to face the direction of travel
(body +X along the leg, body +Z as close to world +Z as possible), translate, rotate to the goal
attitude. Setpoints are emitted at every ramp breakpoint and every half control period
(``1 / (2 desired_rate)``); the last one is at rest. A request of fewer than 2 poses answers
NOT_ENOUGH_STATES; when nothing moves it answers ALREADY_THERE.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner_scp.core.problem import trapezoid_time
from planner_scp.core.quaternion import conjugate, multiply, normalize
from planner_scp.core.segment import Segment, rotation_vector_to_quaternion
from planner_scp.ros.interface import PlanResponse


@dataclass(frozen=True)
class TrapezoidalSettings:
    """Limits and options of one request (Astrobee's Plan goal fields + planner_trapezoidal.config)."""

    desired_vel: float = 0.2
    desired_accel: float = 0.0175
    desired_omega: float = 0.1745
    desired_alpha: float = 0.1745
    desired_rate: float = 1.0
    faceforward: bool = False
    faceforward_shim: float = 0.2
    epsilon: float = 1e-3


@dataclass(frozen=True)
class _Ramp:
    """Rest-to-rest trapezoid over ``distance`` in ``duration`` with acceleration ``accel``."""

    distance: float
    duration: float
    accel: float
    cruise: float

    @staticmethod
    def fair(distance: float, duration: float, vmax: float, amax: float) -> _Ramp:
        if distance <= 0 or duration <= 0:
            return _Ramp(0.0, duration, 0.0, 0.0)
        # cruise speed v with accel amax covering `distance` in `duration`: v^2 - a T v + a d = 0
        disc = max(0.0, (amax * duration) ** 2 - 4.0 * amax * distance)
        v = 0.5 * (amax * duration - math.sqrt(disc))
        return _Ramp(distance, duration, amax, min(v, vmax * (1 + 1e-12)))

    @property
    def t_accel(self) -> float:
        return self.cruise / self.accel if self.accel > 0 else 0.0

    def breakpoints(self) -> list[float]:
        ta = self.t_accel
        return [0.0, ta, self.duration - ta, self.duration] if self.distance > 0 else [0.0, self.duration]

    def at(self, t: float) -> tuple[float, float, float]:
        """(s, s_dot, s_ddot) at ``t``; the acceleration is the one that holds just after ``t``."""
        if self.distance <= 0:
            return 0.0, 0.0, 0.0
        a, v, ta, T = self.accel, self.cruise, self.t_accel, self.duration
        if t < ta - 1e-12:
            return 0.5 * a * t * t, a * t, a
        if t < T - ta - 1e-12:
            return 0.5 * a * ta * ta + v * (t - ta), v, 0.0
        td = max(0.0, T - t)
        if td <= 1e-12:
            return self.distance, 0.0, 0.0
        return self.distance - 0.5 * a * td * td, a * td, -a


def _matrix_to_quaternion(m: np.ndarray) -> np.ndarray:
    """Scalar-last quaternion of a rotation matrix (Shepperd's method)."""
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = normalize(np.asarray(q))
    return q if q[3] >= 0 else -q


def facing_quaternion(direction: np.ndarray) -> np.ndarray:
    """Attitude with body +X along ``direction`` and body +Z as close to world +Z as possible."""
    x = np.asarray(direction, float) / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.99 else np.array([0.0, -1.0, 0.0])
    z = up - np.dot(up, x) * x
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    return _matrix_to_quaternion(np.column_stack([x, y, z]))


def _relative_rotation(q0: np.ndarray, q1: np.ndarray) -> tuple[float, np.ndarray]:
    """(angle, body-frame unit axis) of the shortest rotation from q0 to q1."""
    dq = normalize(multiply(conjugate(q0), q1))
    if dq[3] < 0:
        dq = -dq
    s = float(np.linalg.norm(dq[:3]))
    angle = 2.0 * math.atan2(s, float(dq[3]))
    axis = dq[:3] / s if s > 1e-12 else np.array([1.0, 0.0, 0.0])
    return angle, axis


def _sample_times(breakpoints: list[float], grid: list[float], duration: float, tol: float = 1e-6) -> list[float]:
    """Breakpoints plus grid times, sorted, without near-duplicates.

    A grid time within ``tol`` of a breakpoint is dropped (a setpoint an instant before a breakpoint
    would carry the wrong acceleration for the whole next interval), and of breakpoints closer than
    ``tol`` only the last is kept (it is evaluated after all of them). Segment times go out in whole
    nanoseconds, so nearly equal times would otherwise arrive equal and fail validation.
    """
    bps = sorted(t for t in breakpoints if 0.0 <= t <= duration)
    kept: list[float] = []
    for t in bps:
        if kept and t - kept[-1] < tol:
            kept[-1] = t
        else:
            kept.append(t)
    extra = [t for t in grid if 0.0 <= t <= duration and all(abs(t - b) >= tol for b in kept)]
    return sorted(kept + extra)


def _leg(p0: np.ndarray, q0: np.ndarray, p1: np.ndarray, q1: np.ndarray, cfg: TrapezoidalSettings,
         min_duration: float = 0.0) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray, np.ndarray]]:
    """Setpoints (t, p, q, v, w, a, alpha) of one straight-line + single-axis-rotation leg, t from 0."""
    delta = p1 - p0
    dist = float(np.linalg.norm(delta))
    angle, axis = _relative_rotation(q0, q1)
    if dist < cfg.epsilon:
        dist = 0.0
    if angle < cfg.epsilon:
        angle = 0.0
    if dist == 0.0 and angle == 0.0:
        return []
    lin_t = trapezoid_time(dist, cfg.desired_vel, cfg.desired_accel)
    rot_t = trapezoid_time(angle, cfg.desired_omega, cfg.desired_alpha)
    duration = max(lin_t, rot_t, min_duration)
    lin = _Ramp.fair(dist, duration, cfg.desired_vel, cfg.desired_accel)
    rot = _Ramp.fair(angle, duration, cfg.desired_omega, cfg.desired_alpha)
    unit = delta / dist if dist > 0 else np.zeros(3)
    half_period = 0.5 / cfg.desired_rate
    out = []
    for t in _sample_times(lin.breakpoints() + rot.breakpoints(), np.arange(0.0, duration, half_period).tolist(),
                           duration):
        s, sd, sdd = lin.at(t)
        th, thd, thdd = rot.at(t)
        q = normalize(multiply(q0, rotation_vector_to_quaternion(axis * th)))
        out.append((t, p0 + unit * s, q, unit * sd, axis * thd, unit * sdd, axis * thdd))
    # the exact end pose (the ramps end there up to rounding)
    t_end, _, _, _, _, _, _ = out[-1]
    out[-1] = (t_end, p1.copy(), normalize(q1), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    return out


def plan_trapezoidal(poses: Sequence[tuple[Sequence[float], Sequence[float]]], cfg: TrapezoidalSettings,
                     leg_durations: Sequence[float] | None = None) -> tuple[PlanResponse, str, Segment | None]:
    """Plan through ``poses`` [(position, orientation), ...]; (response code, message, segment).

    ``leg_durations[i]`` (optional) is a minimum duration for leg i (Astrobee uses the stamp
    difference of the requested poses).
    """
    if len(poses) < 2:
        return PlanResponse.NOT_ENOUGH_STATES, f"need at least 2 poses, got {len(poses)}", None
    for name, value in (("desired_vel", cfg.desired_vel), ("desired_accel", cfg.desired_accel),
                        ("desired_omega", cfg.desired_omega), ("desired_alpha", cfg.desired_alpha),
                        ("desired_rate", cfg.desired_rate)):
        if not (value > 0 and math.isfinite(value)):
            return PlanResponse.BAD_ARGUMENTS, f"{name} must be positive, got {value}", None
    pts = [(np.asarray(p, float), normalize(np.asarray(q, float))) for p, q in poses]
    rows: list[tuple] = []
    offset = 0.0
    for i in range(len(pts) - 1):
        (p0, q0), (p1, q1) = pts[i], pts[i + 1]
        min_dur = float(leg_durations[i]) if leg_durations is not None and i < len(leg_durations) else 0.0
        legs = [(p0, q0, p1, q1)]
        if cfg.faceforward and np.linalg.norm(p1 - p0) > cfg.faceforward_shim:
            qf = facing_quaternion(p1 - p0)
            legs = [(p0, q0, p0, qf), (p0, qf, p1, qf), (p1, qf, p1, q1)]
        for j, (a, qa, b, qb) in enumerate(legs):
            leg = _leg(a, qa, b, qb, cfg, min_dur if (len(legs) == 1 or j == 1) else 0.0)
            if not leg:
                continue
            if rows:
                rows.pop()  # the previous leg's end pose is this leg's start (at rest)
            rows.extend((offset + r[0], *r[1:]) for r in leg)
            offset += leg[-1][0]
    if len(rows) < 2:
        last_p, last_q = pts[-1]
        return PlanResponse.ALREADY_THERE, "already at the requested poses", Segment.hold(last_p, last_q)
    arr = list(zip(*rows, strict=True))
    seg = Segment(t=np.asarray(arr[0]), position=np.asarray(arr[1]), orientation=np.asarray(arr[2]),
                  velocity=np.asarray(arr[3]), omega=np.asarray(arr[4]), accel=np.asarray(arr[5]),
                  alpha=np.asarray(arr[6]))
    return PlanResponse.SUCCESS, f"trapezoidal segment of {len(seg)} setpoints, {seg.duration:.1f} s", seg
