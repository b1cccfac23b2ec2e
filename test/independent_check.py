"""A feasibility check that shares nothing with the solver: scipy's DOP853 re-integrates every
interval, constraints are evaluated with true norms and a clamp-based box distance, densely
between knots."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def _f(robot):
    m, J = robot.mass, robot.inertia

    def f(_t, x, u):
        q, w = x[6:10], x[10:13]
        qx, qy, qz, qw = q
        wx, wy, wz = w
        dq = 0.5 * np.array([qw * wx - qz * wy + qy * wz, qz * wx + qw * wy - qx * wz,
                             -qy * wx + qx * wy + qw * wz, -qx * wx - qy * wy - qz * wz])
        dw = (u[3:] - np.cross(w, J * w)) / J
        return np.concatenate([x[3:6], u[:3] / m, dq, dw])
    return f


def _box_distance(p, lo, hi):
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    outside = np.linalg.norm(d, axis=-1)
    inside = np.min(np.minimum(p - lo, hi - p), axis=-1)
    return np.where(outside > 0, outside, -inside)


def independent_violations(problem, traj, samples_per_interval: int = 6) -> dict[str, float]:
    f = _f(problem.robot)
    x, u, t = traj.x, traj.u, traj.t
    lim = problem.limits
    out = {"defect_pos": 0.0, "defect_att": 0.0, "speed": 0.0, "rate": 0.0, "keep_out": 0.0, "keep_in": 0.0}
    dense = []
    for k in range(len(u)):
        sol = solve_ivp(f, (t[k], t[k + 1]), x[k], args=(u[k],), method="DOP853", rtol=1e-10, atol=1e-12,
                        dense_output=True)
        end = sol.y[:, -1]
        out["defect_pos"] = max(out["defect_pos"], float(np.linalg.norm(end[:3] - x[k + 1, :3])))
        out["defect_att"] = max(out["defect_att"], float(np.linalg.norm(end[6:10] - x[k + 1, 6:10])))
        dense.append(sol.sol(np.linspace(t[k], t[k + 1], samples_per_interval)).T)
    path = np.vstack(dense)
    out["speed"] = float(np.max(np.linalg.norm(path[:, 3:6], axis=1)) / lim.v_max - 1)
    out["rate"] = float(np.max(np.linalg.norm(path[:, 10:13], axis=1)) / lim.w_max - 1)
    out["force"] = float(np.max(np.linalg.norm(u[:, :3], axis=1)) / lim.f_max - 1)
    out["moment"] = float(np.max(np.linalg.norm(u[:, 3:], axis=1)) / lim.m_max - 1)
    lo, hi = problem.environment.keep_in.lo + problem.robot_radius, problem.environment.keep_in.hi - problem.robot_radius
    out["keep_in"] = float(np.max(np.maximum(lo - path[:, :3], path[:, :3] - hi)))
    for box in problem.obstacles:
        sd = _box_distance(path[:, :3], box.lo, box.hi)
        out["keep_out"] = max(out["keep_out"], float(np.max(problem.robot_radius - sd)))
    q = x[-1, 6:10] / np.linalg.norm(x[-1, 6:10])
    out["goal_attitude"] = 2 * np.arccos(min(1.0, abs(float(q @ problem.goal.orientation))))
    out["goal_position"] = float(np.linalg.norm(x[-1, :3] - problem.goal.position))
    out["terminal_speed"] = float(np.linalg.norm(x[-1, 3:6]) + np.linalg.norm(x[-1, 10:13]))
    return out


def assert_feasible(problem, traj) -> dict[str, float]:
    v = independent_violations(problem, traj)
    assert v["defect_pos"] < 2e-3 and v["defect_att"] < 2e-3, v
    for key in ("speed", "rate", "force", "moment"):
        assert v[key] <= 0.01, (key, v)
    assert v["keep_in"] <= 1e-3, v
    assert v["keep_out"] <= 1e-3, v
    assert v["goal_position"] <= problem.goal_position_tolerance + 1e-3, v
    assert v["goal_attitude"] <= problem.goal_attitude_tolerance + 1e-3, v
    assert v["terminal_speed"] <= 2e-3, v
    return v
