"""Independent feasibility check of a returned trajectory against the *true* problem.

It shares no code with the QP: every interval is re-integrated from its knot with the
controls held (several RK4 sub-steps), and every constraint is evaluated with true Euclidean
norms and exact signed distances, at the knots and along the integrated path between them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner_scp.core.dynamics import NX, Q, R, V, W, rk4_step
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import angle_between
from planner_scp.core.trajectory import Trajectory


@dataclass(frozen=True)
class Tolerances:
    """How far a returned trajectory may be off and still count as feasible."""

    dynamics_position: float = 2e-3  # m, per-interval defect
    dynamics_velocity: float = 1e-3  # m/s
    dynamics_attitude: float = 2e-3  # rad
    dynamics_rate: float = 1e-3  # rad/s
    initial_state: float = 1e-6
    quaternion_norm: float = 1e-3
    goal_position: float = 1e-3  # m beyond delta_goal
    goal_attitude: float = 1e-3  # rad beyond the attitude tolerance
    terminal_velocity: float = 1e-3  # m/s
    terminal_rate: float = 1e-3  # rad/s
    norm_relative: float = 0.01  # ||v||, ||w||, ||F||, ||M|| may exceed their limit by 1 %
    keep_in: float = 1e-3  # m
    keep_out: float = 1e-3  # m of penetration of the robot sphere into a keep-out box
    clearance: float = 5e-3  # m short of radius + clearance at the knots
    planar: float = 1e-4


@dataclass
class FeasibilityReport:
    """Largest violation of each constraint (0 when satisfied) and the verdict."""

    violations: dict[str, float] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    @property
    def feasible(self) -> bool:
        return not self.failures

    def summary(self) -> str:
        if self.feasible:
            return "feasible"
        return "violates " + ", ".join(f"{n} ({self.violations[n]:.3g})" for n in self.failures)


def _fine_path(problem: PlanProblem, traj: Trajectory, substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """Integrate each interval from its own knot: end states (N,13) and all sub-step states (N*substeps,13)."""
    h = problem.dt / substeps
    x = traj.x[:-1].copy()
    subs = np.empty((substeps, x.shape[0], NX))
    for s in range(substeps):
        x = rk4_step(x, traj.u, h, problem.robot)
        subs[s] = x
    return x, subs.transpose(1, 0, 2).reshape(-1, NX)


def check(problem: PlanProblem, traj: Trajectory, tol: Tolerances | None = None, substeps: int = 8) -> FeasibilityReport:
    """Check ``traj`` against every constraint of ``problem``."""
    tol = tol or Tolerances()
    rep = FeasibilityReport()
    viol = rep.violations
    if not traj.is_finite():
        viol["finite"] = float("inf")
        rep.failures.append("finite")
        return rep
    lim, pb = problem.limits, problem
    x, u = traj.x, traj.u
    ends, path = _fine_path(problem, traj, substeps)
    states = np.vstack([x, path])  # knots and the integrated path between them
    viol["initial_state"] = float(np.max(np.abs(x[0] - pb.start.as_vector())))
    viol["dynamics_position"] = float(np.max(np.linalg.norm(ends[:, R] - x[1:, R], axis=1)))
    viol["dynamics_velocity"] = float(np.max(np.linalg.norm(ends[:, V] - x[1:, V], axis=1)))
    viol["dynamics_attitude"] = float(np.max(angle_between(ends[:, Q], x[1:, Q])))
    viol["dynamics_rate"] = float(np.max(np.linalg.norm(ends[:, W] - x[1:, W], axis=1)))
    viol["quaternion_norm"] = float(np.max(np.abs(np.linalg.norm(x[:, Q], axis=1) - 1.0)))
    viol["goal_position"] = max(0.0, float(np.linalg.norm(x[-1, R] - pb.goal.position)) - pb.goal_position_tolerance)
    viol["goal_attitude"] = max(0.0, float(angle_between(x[-1, Q], pb.goal.orientation)) - pb.goal_attitude_tolerance)
    viol["terminal_velocity"] = float(np.linalg.norm(x[-1, V]))
    viol["terminal_rate"] = float(np.linalg.norm(x[-1, W]))
    viol["speed"] = max(0.0, float(np.max(np.linalg.norm(states[:, V], axis=1))) / lim.v_max - 1.0)
    viol["rate"] = max(0.0, float(np.max(np.linalg.norm(states[:, W], axis=1))) / lim.w_max - 1.0)
    viol["force"] = max(0.0, float(np.max(np.linalg.norm(u[:, :3], axis=1))) / lim.f_max - 1.0)
    viol["moment"] = max(0.0, float(np.max(np.linalg.norm(u[:, 3:], axis=1))) / lim.m_max - 1.0)
    keep = pb.environment.keep_in
    r = states[:, R]
    over = np.maximum(keep.lo + pb.robot_radius - r, r - (keep.hi - pb.robot_radius))
    viol["keep_in"] = max(0.0, float(np.max(over)))
    viol["keep_out"] = 0.0
    viol["clearance"] = 0.0
    for box in pb.keep_outs:
        sd_path, _ = box.signed_distance(r)
        viol["keep_out"] = max(viol["keep_out"], float(np.max(pb.robot_radius - sd_path)))
        sd_knots, _ = box.signed_distance(x[:, R])
        viol["clearance"] = max(viol["clearance"], float(np.max(pb.safe_distance - sd_knots)))
    viol["keep_out"] = max(0.0, viol["keep_out"])
    viol["clearance"] = max(0.0, viol["clearance"])
    if pb.environment.planar:
        viol["planar"] = float(max(np.max(np.abs(states[:, 2] - pb.environment.plane_z)),
                                   np.max(np.abs(states[:, [5, 6, 7, 10, 11]])), np.max(np.abs(u[:, [2, 3, 4]]))))
    limits = {
        "initial_state": tol.initial_state, "dynamics_position": tol.dynamics_position,
        "dynamics_velocity": tol.dynamics_velocity, "dynamics_attitude": tol.dynamics_attitude,
        "dynamics_rate": tol.dynamics_rate, "quaternion_norm": tol.quaternion_norm,
        "goal_position": tol.goal_position, "goal_attitude": tol.goal_attitude,
        "terminal_velocity": tol.terminal_velocity, "terminal_rate": tol.terminal_rate,
        "speed": tol.norm_relative, "rate": tol.norm_relative, "force": tol.norm_relative,
        "moment": tol.norm_relative, "keep_in": tol.keep_in, "keep_out": tol.keep_out,
        "clearance": tol.clearance, "planar": tol.planar,
    }
    rep.failures = [name for name, value in viol.items() if value > limits[name]]
    return rep
