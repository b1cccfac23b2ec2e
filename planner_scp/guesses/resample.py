"""A trajectory on another grid (another N or horizon, e.g. a solution file) onto the problem's grid.

Time is normalised, ``tau = t / T``: the trajectory is replayed over the problem's horizon, so a
longer horizon is a slower replay of the same path (velocities and rates scale by ``T_src / T``,
forces and moments by its square). Positions and velocities are interpolated as the cubic Hermite
curve they define, attitudes between neighbouring knots (normalised linear interpolation), rates
linearly; the held controls are sampled at the new intervals' midpoints. The result is a guess, not a plan: the guess path makes
it agree with the dynamics afterwards (:mod:`planner_scp.guesses.consistency`).
"""

from __future__ import annotations

import numpy as np

from planner_scp.core.dynamics import Q, R, V, W
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import normalize
from planner_scp.core.trajectory import Trajectory


def same_grid(traj: Trajectory, problem: PlanProblem) -> bool:
    """``traj`` is on ``problem``'s grid already (same N and horizon)."""
    return traj.num_knots == problem.num_knots and bool(np.isclose(traj.t[-1], problem.horizon_s, rtol=1e-9))


def resample(traj: Trajectory, problem: PlanProblem) -> Trajectory:
    """``traj`` replayed on ``problem``'s knots (see the module docstring)."""
    if same_grid(traj, problem):
        return traj
    t_src = np.asarray(traj.t, dtype=float)
    horizon_src = float(t_src[-1])
    if not horizon_src > 0 or np.any(np.diff(t_src) <= 0):
        raise ValueError("a trajectory to resample needs increasing times from 0 to a positive horizon")
    tau_src = t_src / horizon_src
    speed = horizon_src / problem.horizon_s  # d tau_dst / d tau_src in time units
    tau = problem.times / problem.horizon_s
    seg = np.clip(np.searchsorted(tau_src, tau, side="right") - 1, 0, traj.num_knots - 1)
    h = tau_src[seg + 1] - tau_src[seg]
    s = np.clip((tau - tau_src[seg]) / h, 0.0, 1.0)[:, None]
    x0, x1 = traj.x[seg], traj.x[seg + 1]
    x = np.empty((tau.size, traj.x.shape[1]))
    # cubic Hermite on positions with the velocities as tangents (d r / d tau = v * T_src)
    m0, m1 = x0[:, V] * horizon_src * h[:, None], x1[:, V] * horizon_src * h[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    x[:, R] = h00 * x0[:, R] + h10 * m0 + h01 * x1[:, R] + h11 * m1
    x[:, V] = ((1 - s) * x0[:, V] + s * x1[:, V]) * speed
    x[:, W] = ((1 - s) * x0[:, W] + s * x1[:, W]) * speed
    q1 = x1[:, Q] * np.where(np.sum(x0[:, Q] * x1[:, Q], axis=1) < 0, -1.0, 1.0)[:, None]
    x[:, Q] = normalize((1 - s) * x0[:, Q] + s * q1)  # neighbouring knots: nlerp is slerp to rounding
    mid = (np.arange(problem.num_knots) + 0.5) / problem.num_knots
    interval = np.clip(np.searchsorted(tau_src, mid, side="right") - 1, 0, traj.num_knots - 1)
    u = traj.u[interval] * speed ** 2
    return Trajectory(t=problem.times, x=x, u=u)
