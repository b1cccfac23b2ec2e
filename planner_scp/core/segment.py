"""A control segment: time-stamped setpoints (pose, twist, acceleration), like Astrobee's ff_msgs/Segment.

This is what a planner hands to the choreographer and the controller. Each setpoint ``k`` holds

* ``t`` seconds from the segment start,
* ``position`` (world, m) and ``orientation`` (scalar-last unit quaternion, body to world),
* ``velocity`` (world, m/s) and ``omega`` (body, rad/s),
* ``accel`` (world, m/s^2) and ``alpha`` (body, rad/s^2), held until the next setpoint.

Between setpoints the motion is the one of constant acceleration from setpoint ``k`` (as
Astrobee's ``FlightUtil::Resample`` integrates it): exact for the translational double
integrator under GuSTO's zero-order-hold force, and second-order accurate for the attitude.
The last setpoint carries zero twist and acceleration, as in the flight planner.

ROS-free: the node converts it to trajectory_msgs/MultiDOFJointTrajectory (see planner_scp.ros.convert).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner_scp.core.dynamics import Q, R, V, W, rk4_step
from planner_scp.core.problem import RobotModel
from planner_scp.core.quaternion import multiply, normalize
from planner_scp.core.trajectory import Trajectory


def rotation_vector_to_quaternion(theta: np.ndarray) -> np.ndarray:
    """Unit quaternion (scalar-last) of the rotation vectors ``theta`` (..., 3)."""
    theta = np.asarray(theta, dtype=float)
    angle = np.linalg.norm(theta, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle -> 1/2 for small angles
    scale = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([theta * scale, np.cos(half)], axis=-1)


@dataclass(frozen=True)
class Setpoint:
    """The reference at one instant."""

    position: np.ndarray
    orientation: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    accel: np.ndarray
    alpha: np.ndarray


@dataclass(frozen=True)
class Segment:
    """Setpoints of one motion; arrays have one row per setpoint (see the module docstring)."""

    t: np.ndarray  # (K,)
    position: np.ndarray  # (K, 3)
    orientation: np.ndarray  # (K, 4)
    velocity: np.ndarray  # (K, 3)
    omega: np.ndarray  # (K, 3)
    accel: np.ndarray  # (K, 3)
    alpha: np.ndarray  # (K, 3)

    def __post_init__(self) -> None:
        k = np.asarray(self.t).shape[0]
        for name, width in (("position", 3), ("orientation", 4), ("velocity", 3), ("omega", 3),
                            ("accel", 3), ("alpha", 3)):
            shape = np.asarray(getattr(self, name)).shape
            if shape != (k, width):
                raise ValueError(f"segment {name} has shape {shape}, expected ({k}, {width})")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last setpoint."""
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def is_finite(self) -> bool:
        """Whether no array holds NaN or infinity."""
        return all(bool(np.all(np.isfinite(getattr(self, n)))) for n in
                   ("t", "position", "orientation", "velocity", "omega", "accel", "alpha"))

    def shifted(self, offset_s: float) -> Segment:
        """The same segment with every time increased by ``offset_s``."""
        return Segment(self.t + offset_s, self.position, self.orientation, self.velocity, self.omega,
                       self.accel, self.alpha)

    def sample(self, time_s: float) -> Setpoint:
        """The reference at ``time_s`` (clamped to the segment; after the end: the last setpoint)."""
        t = self.t
        if time_s <= t[0]:
            k, tau = 0, 0.0
        elif time_s >= t[-1]:
            k, tau = len(self) - 1, 0.0
        else:
            k = int(np.searchsorted(t, time_s, side="right") - 1)
            tau = float(time_s - t[k])
        return self._propagate(k, tau)

    def sample_many(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised (position, orientation, velocity, omega) at ``times`` (clamped)."""
        times = np.clip(np.asarray(times, dtype=float), self.t[0], self.t[-1])
        k = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self) - 1)
        tau = times - self.t[k]
        tau_c = tau[:, None]
        pos = self.position[k] + self.velocity[k] * tau_c + 0.5 * self.accel[k] * tau_c ** 2
        vel = self.velocity[k] + self.accel[k] * tau_c
        omega = self.omega[k] + self.alpha[k] * tau_c
        dq = rotation_vector_to_quaternion(self.omega[k] * tau_c + 0.5 * self.alpha[k] * tau_c ** 2)
        quat = normalize(multiply(self.orientation[k], dq))
        return pos, quat, vel, omega

    def _propagate(self, k: int, tau: float) -> Setpoint:
        p = self.position[k] + self.velocity[k] * tau + 0.5 * self.accel[k] * tau * tau
        v = self.velocity[k] + self.accel[k] * tau
        w = self.omega[k] + self.alpha[k] * tau
        dq = rotation_vector_to_quaternion(self.omega[k] * tau + 0.5 * self.alpha[k] * tau * tau)
        q = normalize(multiply(self.orientation[k], dq))
        return Setpoint(p, q, v, w, self.accel[k].copy(), self.alpha[k].copy())

    @staticmethod
    def from_trajectory(traj: Trajectory, robot: RobotModel, min_rate_hz: float = 1.0) -> Segment:
        """Setpoints of a GuSTO trajectory: one per knot, plus RK4-integrated ones in between when
        the knot spacing exceeds ``1 / min_rate_hz`` (Astrobee's ``desired_rate``).

        Accelerations are the controls' effect: ``a_k = F_k / m`` and
        ``alpha_k = J^-1 (M_k - w_k x J w_k)``; the last setpoint has zero twist and acceleration.
        """
        if min_rate_hz <= 0 or not math.isfinite(min_rate_hz):
            raise ValueError(f"min_rate_hz must be positive, got {min_rate_hz}")
        x, u, t = traj.x, traj.u, traj.t
        n = u.shape[0]
        rows_t, rows_x, rows_u = [], [], []
        for k in range(n):
            dt = float(t[k + 1] - t[k])
            pieces = max(1, math.ceil(dt * min_rate_hz - 1e-9))
            h = dt / pieces
            xs = x[k].copy()
            for j in range(pieces):
                rows_t.append(t[k] + j * h)
                rows_x.append(xs.copy() if j else x[k])
                rows_u.append(u[k])
                if j + 1 < pieces:
                    xs = rk4_step(xs, u[k], h, robot)
                    xs[Q] /= np.linalg.norm(xs[Q])
        rows_t.append(t[-1])
        rows_x.append(x[-1])
        xs_all = np.asarray(rows_x, dtype=float)
        us = np.asarray(rows_u, dtype=float).reshape(-1, 6)
        J = robot.inertia
        w = xs_all[:-1, W]
        accel = np.zeros((len(rows_t), 3))
        alpha = np.zeros((len(rows_t), 3))
        accel[:-1] = us[:, :3] / robot.mass
        alpha[:-1] = (us[:, 3:] - np.cross(w, J * w)) / J
        vel = xs_all[:, V].copy()
        omega = xs_all[:, W].copy()
        vel[-1] = 0.0
        omega[-1] = 0.0
        return Segment(t=np.asarray(rows_t, dtype=float), position=xs_all[:, R].copy(),
                       orientation=normalize(xs_all[:, Q]), velocity=vel, omega=omega, accel=accel, alpha=alpha)

    @staticmethod
    def hold(position: np.ndarray, orientation: np.ndarray) -> Segment:
        """A one-setpoint segment at rest (what an ALREADY_THERE answer carries)."""
        z = np.zeros((1, 3))
        return Segment(np.zeros(1), np.asarray(position, float).reshape(1, 3),
                       normalize(np.asarray(orientation, float)).reshape(1, 4), z, z.copy(), z.copy(), z.copy())
