"""The in-process 6-DOF simulator, ROS-free: plant, tracking controller, localization model.

* **Plant**: the continuous rigid-body dynamics of :mod:`planner_scp.core.dynamics` (force in world,
  moment in body), integrated with one RK4 step per control period at ``rate_hz`` (62.5 Hz like
  Astrobee's GNC loop), optional white force / moment noise.
* **Controller** (Astrobee CTL-like): PD(+I) on position and attitude around the segment's
  reference with feed-forward of its accelerations; Astrobee's nominal ISS gains
  (pos_kp 0.6, pos_ki 1e-4, vel_kd 1.2, att_kp 4, att_ki 0.002, omega_kd 3.2, all applied as
  accelerations, i.e. multiplied by mass / inertia), gyroscopic feed-forward ``w x J w``, and
  per-axis saturation. Modes: ``idle`` (no wrench), ``stop`` (hold a pose at rest), ``nominal``
  (follow a segment; at its end the final setpoint is held and the segment reported done).
* **Localization**: the estimate the controller (and loc/pose) uses is truth plus a random-walk
  position drift (``drift_rate`` m/sqrt(s)) and white noise; inside a *lost-confidence region*
  (boxes) the confidence drops to 2 ("lost"), the estimate dead-reckons away at
  ``lost_drift_rate`` m/s and loc/pose is not published; leaving the region relocalizes (the
  lost offset snaps back to zero), as a real map-based fix would.

All randomness comes from one seeded generator, so a run is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from planner_scp.core.dynamics import NX, Q, R, V, W
from planner_scp.core.problem import Box, RobotModel
from planner_scp.core.quaternion import angle_between, conjugate, multiply, normalize
from planner_scp.core.segment import Segment, Setpoint, rotation_vector_to_quaternion

CONTROL_RATE_HZ = 62.5


def _derivative(x: list[float], f: tuple[float, float, float], m_b: tuple[float, float, float],
                mass: float, J: tuple[float, float, float]) -> list[float]:
    """x' = f(x, u) for one state, in plain floats (the same equations as planner_scp.core.dynamics.continuous,
    written out because numpy's per-call overhead dominates for a single 13-vector)."""
    qx, qy, qz, qw = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    jx, jy, jz = J
    hx, hy, hz = jx * wx, jy * wy, jz * wz  # J w
    return [
        x[3], x[4], x[5],
        f[0] / mass, f[1] / mass, f[2] / mass,
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy + qz * wx - qx * wz),
        0.5 * (qw * wz + qx * wy - qy * wx),
        -0.5 * (qx * wx + qy * wy + qz * wz),
        (m_b[0] - (wy * hz - wz * hy)) / jx,
        (m_b[1] - (wz * hx - wx * hz)) / jy,
        (m_b[2] - (wx * hy - wy * hx)) / jz,
    ]


def rk4_single(x: np.ndarray, force: np.ndarray, moment: np.ndarray, dt: float, robot: RobotModel) -> np.ndarray:
    """One RK4 step of the rigid-body dynamics for a single state, controls held."""
    mass, J = robot.mass, tuple(float(v) for v in robot.inertia)
    f = (float(force[0]), float(force[1]), float(force[2]))
    m = (float(moment[0]), float(moment[1]), float(moment[2]))
    x0 = [float(v) for v in x]
    k1 = _derivative(x0, f, m, mass, J)
    k2 = _derivative([a + 0.5 * dt * b for a, b in zip(x0, k1, strict=True)], f, m, mass, J)
    k3 = _derivative([a + 0.5 * dt * b for a, b in zip(x0, k2, strict=True)], f, m, mass, J)
    k4 = _derivative([a + dt * b for a, b in zip(x0, k3, strict=True)], f, m, mass, J)
    return np.array([a + dt / 6.0 * (b + 2.0 * c + 2.0 * d + e)
                     for a, b, c, d, e in zip(x0, k1, k2, k3, k4, strict=True)])


@dataclass(frozen=True)
class ControllerGains:
    """Astrobee nominal ISS gains (astrobee/config/gnc.config) and assumed actuator limits.

    The force/torque saturation is not in the reference material; the values below are generous
    placeholders well above what the planner asks for (0.17 N, 0.025 N m in nominal mode).
    """

    pos_kp: float = 0.6
    pos_ki: float = 1e-4
    vel_kd: float = 1.2
    att_kp: float = 4.0
    att_ki: float = 0.002
    omega_kd: float = 3.2
    force_limit: float = 0.6  # N per axis
    torque_limit: float = 0.1  # N m per axis
    integral_limit: float = 0.1  # clamp of the integrated position (m s) and attitude (rad s) errors


@dataclass(frozen=True)
class LocalizationConfig:
    """Localization error model (see the module docstring); all zero means perfect localization."""
    drift_rate: float = 0.0  # m / sqrt(s), random walk of the position estimate
    position_noise: float = 0.0  # m, white
    attitude_noise: float = 0.0  # rad, white
    velocity_noise: float = 0.0  # m/s, white
    omega_noise: float = 0.0  # rad/s, white
    lost_regions: tuple[Box, ...] = ()
    lost_drift_rate: float = 0.01  # m/s while lost


@dataclass(frozen=True)
class Estimate:
    """What localization reports (gnc/ekf, loc/pose)."""

    position: np.ndarray
    orientation: np.ndarray
    velocity: np.ndarray  # world
    omega: np.ndarray  # body
    confidence: int  # 0 good, 1 poor, 2 lost (ff_msgs/EkfState)
    position_std: float
    attitude_std: float


class Mode(str, Enum):
    """Controller mode: no wrench, hold a pose, or follow a segment."""
    IDLE = "idle"
    STOP = "stop"
    NOMINAL = "nominal"


@dataclass(frozen=True)
class TrackingErrors:
    """Distances between reference and estimate (m, rad, m/s, rad/s)."""
    position: float
    attitude: float
    velocity: float
    omega: float


@dataclass(frozen=True)
class StepOutput:
    """Everything one control step produced."""

    t: float
    truth: np.ndarray  # (13,)
    estimate: Estimate
    force_world: np.ndarray
    moment_body: np.ndarray
    reference: Setpoint | None
    errors: TrackingErrors | None
    segment_done: bool  # the segment in execution finished during this step
    segment_progress: float  # fraction of the executing segment's duration elapsed (nan when none)


class Localization:
    """Localization model (see the module docstring)."""

    def __init__(self, config: LocalizationConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self.bias = np.zeros(3)
        self.lost_offset = np.zeros(3)
        self._lost_dir = np.zeros(3)
        self.lost = False
        self._drift_var = 0.0

    def update(self, x: np.ndarray, dt: float) -> Estimate:
        """Advance the error model by ``dt`` and return the estimate of the true state ``x``."""
        c = self.config
        if c.drift_rate > 0:
            self.bias += self.rng.normal(0.0, c.drift_rate * math.sqrt(dt), 3)
            self._drift_var += c.drift_rate ** 2 * dt
        inside = any(bool(b.contains(x[R])) for b in c.lost_regions)
        if inside and not self.lost:
            d = self.rng.normal(size=3)
            self._lost_dir = d / np.linalg.norm(d)
        if not inside and self.lost:
            self.lost_offset = np.zeros(3)
        self.lost = inside
        if self.lost:
            self.lost_offset += self._lost_dir * c.lost_drift_rate * dt
        p = x[R] + self.bias + self.lost_offset
        if c.position_noise > 0:
            p = p + self.rng.normal(0.0, c.position_noise, 3)
        q = x[Q]
        if c.attitude_noise > 0:
            q = normalize(multiply(q, rotation_vector_to_quaternion(self.rng.normal(0.0, c.attitude_noise, 3))))
        v = x[V] + (self.rng.normal(0.0, c.velocity_noise, 3) if c.velocity_noise > 0 else 0.0)
        w = x[W] + (self.rng.normal(0.0, c.omega_noise, 3) if c.omega_noise > 0 else 0.0)
        pos_std = math.sqrt(self._drift_var + c.position_noise ** 2)
        if self.lost:
            pos_std = max(pos_std, float(np.linalg.norm(self.lost_offset)), 1.0)
        return Estimate(p, normalize(q), np.asarray(v, float), np.asarray(w, float), 2 if self.lost else 0,
                        pos_std, c.attitude_noise)


class TrackingController:
    """PD(+I) tracking with acceleration feed-forward (see the module docstring)."""

    def __init__(self, robot: RobotModel, gains: ControllerGains | None = None) -> None:
        self.robot = robot
        self.gains = gains or ControllerGains()
        self.reset_integrators()

    def reset_integrators(self) -> None:
        """Clear the integral terms (new segment or new hold pose)."""
        self.int_pos = np.zeros(3)
        self.int_att = np.zeros(3)

    def wrench(self, est: Estimate, ref: Setpoint, dt: float) -> tuple[np.ndarray, np.ndarray, TrackingErrors]:
        """(force world, moment body, errors) that track ``ref`` from the estimate ``est``."""
        g, m, J = self.gains, self.robot.mass, self.robot.inertia
        e_pos = ref.position - est.position
        e_vel = ref.velocity - est.velocity
        q_err = multiply(conjugate(est.orientation), ref.orientation)
        if q_err[3] < 0:
            q_err = -q_err
        e_att = 2.0 * q_err[:3]  # body-frame rotation vector (small-angle), current -> reference
        e_w = ref.omega - est.omega
        lim = g.integral_limit
        self.int_pos = np.clip(self.int_pos + e_pos * dt, -lim, lim)
        self.int_att = np.clip(self.int_att + e_att * dt, -lim, lim)
        force = m * (ref.accel + g.pos_kp * e_pos + g.vel_kd * e_vel + g.pos_ki * self.int_pos)
        w = est.omega
        alpha_cmd = ref.alpha + g.att_kp * e_att + g.omega_kd * e_w + g.att_ki * self.int_att
        jw = J * w
        moment = J * alpha_cmd + np.array([w[1] * jw[2] - w[2] * jw[1], w[2] * jw[0] - w[0] * jw[2],
                                           w[0] * jw[1] - w[1] * jw[0]])
        force = np.clip(force, -g.force_limit, g.force_limit)
        moment = np.clip(moment, -g.torque_limit, g.torque_limit)
        errors = TrackingErrors(float(np.linalg.norm(e_pos)),
                                float(angle_between(est.orientation, ref.orientation)),
                                float(np.linalg.norm(e_vel)), float(np.linalg.norm(e_w)))
        return force, moment, errors


@dataclass
class Simulator:
    """Plant + controller + localization, stepped by :meth:`step` at ``rate_hz``."""

    robot: RobotModel
    x0: np.ndarray
    rate_hz: float = CONTROL_RATE_HZ
    gains: ControllerGains = field(default_factory=ControllerGains)
    localization: LocalizationConfig = field(default_factory=LocalizationConfig)
    force_noise_std: float = 0.0  # N, white, per axis (world)
    torque_noise_std: float = 0.0  # N m, white, per axis (body)
    seed: int = 0
    initial_mode: Mode = Mode.STOP

    def __post_init__(self) -> None:
        x0 = np.asarray(self.x0, dtype=float)
        if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"initial state must be 13 finite numbers, got shape {x0.shape}")
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {self.rate_hz}")
        self.x = x0.copy()
        self.x[Q] = normalize(self.x[Q])
        self.t = 0.0
        self.dt = 1.0 / self.rate_hz
        self.rng = np.random.default_rng(self.seed)
        self.loc = Localization(self.localization, self.rng)
        self.controller = TrackingController(self.robot, self.gains)
        self.estimate = self.loc.update(self.x, 0.0)
        self.mode = self.initial_mode
        self.segment: Segment | None = None
        self.segment_start = 0.0
        self._hold = Segment.hold(self.estimate.position, self.estimate.orientation)

    # ------------------------------------------------------------------ commands

    def execute(self, segment: Segment) -> float:
        """Start following ``segment`` (times from 0) now; returns the sim time it starts at."""
        if len(segment) < 1:
            raise ValueError("empty segment")
        self.segment = segment.shifted(-float(segment.t[0]))
        self.segment_start = self.t
        self.mode = Mode.NOMINAL
        self.controller.reset_integrators()
        return self.t

    def stop(self) -> None:
        """Hold the current estimated pose at rest (Astrobee's STOP)."""
        self._hold = Segment.hold(self.estimate.position, self.estimate.orientation)
        self.segment = None
        self.mode = Mode.STOP
        self.controller.reset_integrators()

    def idle(self) -> None:
        """No wrench at all (Astrobee's IDLE)."""
        self.segment = None
        self.mode = Mode.IDLE

    # ------------------------------------------------------------------ stepping

    def reference(self) -> Setpoint | None:
        """The setpoint the controller tracks now (None when idle)."""
        if self.mode is Mode.NOMINAL and self.segment is not None:
            return self.segment.sample(self.t - self.segment_start)
        if self.mode is Mode.STOP:
            return self._hold.sample(0.0)
        return None

    def step(self) -> StepOutput:
        """Advance one control period: measure, control, integrate."""
        est = self.estimate
        ref = self.reference()
        if ref is not None:
            force, moment, errors = self.controller.wrench(est, ref, self.dt)
        else:
            force, moment, errors = np.zeros(3), np.zeros(3), None
        applied_f = force + (self.rng.normal(0.0, self.force_noise_std, 3) if self.force_noise_std > 0 else 0.0)
        applied_m = moment + (self.rng.normal(0.0, self.torque_noise_std, 3) if self.torque_noise_std > 0 else 0.0)
        self.x = rk4_single(self.x, applied_f, applied_m, self.dt, self.robot)
        self.x[Q] = normalize(self.x[Q])
        self.t += self.dt
        self.estimate = self.loc.update(self.x, self.dt)
        done = False
        progress = math.nan
        if self.mode is Mode.NOMINAL and self.segment is not None:
            elapsed = self.t - self.segment_start
            duration = self.segment.duration
            progress = min(1.0, elapsed / duration) if duration > 0 else 1.0
            if elapsed >= duration - 1e-9:
                done = True
                last = self.segment
                self._hold = Segment.hold(last.position[-1], last.orientation[-1])
                self.segment = None
                self.mode = Mode.STOP
        return StepOutput(self.t, self.x.copy(), self.estimate, force, moment, ref, errors, done, progress)
