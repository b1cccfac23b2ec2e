"""Peer solver: the same Astrobee trajectory problem in CasADi + IPOPT, on GuSTO's discretisation.

Same transcription as :mod:`planner_scp.qp` / :mod:`planner_scp.core.dynamics`:

* variables ``X`` (N+1, 13) = (r, v, q, w) and ``U`` (N, 6) = (F, M), zero-order hold;
* dynamics ``x_{k+1} = RK4(x_k, u_k, dt)``: one classical RK4 step of the *same* continuous model
  ``r' = v, v' = F/m, q' = 1/2 Omega(w) q, w' = J^-1 (M - w x J w)`` with the environment's robot;
* cost ``sum_k u_k^T u_k dt``;
* ``x_0 = start``; ``|r_N - r_goal|^2 <= delta_goal^2`` (Euclidean ball);
  ``|vec(q_goal^* (x) q_N)|^2 <= sin^2(tol/2)`` (the rotation angle to the goal is at most ``tol``,
  sign-invariant in q); ``v_N = 0, w_N = 0``. (Diagnostic ``terminal="box"``: the inscribed cubes
  qp.py uses instead of these balls, see :func:`solve`);
* ``|v_k|^2 <= v_max^2``, ``|w_k|^2 <= w_max^2`` (k = 1..N), ``|F_k|^2 <= F_max^2``, ``|M_k|^2 <= M_max^2``
  (k = 0..N-1): the true Euclidean norms, no polytope;
* keep-in box shrunk by the robot radius (variable bounds on r_1..r_N);
* planar environments (granite): z = plane_z, vz = qx = qy = wx = wy = 0 and Fz = Mx = My = 0, as in qp.py;
* keep-out boxes: ``sd(r_k) >= problem.safe_distance`` (k = 1..N) with the exact signed distance of the box,

      d_i  = |r_i - c_i| - h_i                                   (c centre, h half size)
      sd   = sqrt(sum_i max(d_i, 0)^2 + eps^2) - eps + min(max_i d_i, 0),   eps = 1e-6 m.

  On and near the feasible boundary (sd = d_safe > 0) only the outside term is active; there it is C1
  (the curvature jumps where a rounded edge of the inflated box meets a flat face) and the eps guard
  changes the distance by less than 1e-6 m. The inside term (nearest face plane) is non-smooth only
  strictly inside the box, where only infeasible iterates go; it gives IPOPT a non-zero gradient
  pushing a knot out of the box, which a pure squared-hinge formulation would not.

The NLP is written in scaled coordinates (positions relative to the start over a length scale,
velocities over v_max, rates over w_max, forces over F_max, moments over M_max, the cost over
F_max^2 T), the scaling :class:`planner_scp.core.scaling.Scaling` uses; it is an affine change of variables,
the optimum is the same. Problem data enter as NLP parameters, so one solver object is built per
(environment, N, number of obstacles) and reused. Initial guess: :func:`planner_scp.guesses.cold_guess`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from planner_scp.core.feasibility import check
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import conjugate, left_matrix
from planner_scp.core.scaling import Scaling
from planner_scp.core.trajectory import Trajectory
from planner_scp.guesses.cold import cold_guess

NX, NU = 13, 6
SD_EPS = 1e-6
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-6,
    "ipopt.max_iter": 3000,
    "ipopt.linear_solver": "mumps",
}
SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass
class PeerResult:
    status: str  # IPOPT return_status
    success: bool  # IPOPT reports success (Solve_Succeeded / Solved_To_Acceptable_Level)
    cost: float  # sum u^T u dt of the returned controls
    wall_time_s: float  # wall time of the solver call (NLP build excluded)
    build_time_s: float  # time to build the NLP and IPOPT instance (0 when reused from the cache)
    iterations: int
    trajectory: Trajectory
    feasible: bool = False
    failures: list[str] = field(default_factory=list)


def _continuous(x, u, mass: float, inertia: np.ndarray):
    r"""The same model as planner_scp.core.dynamics.continuous, in CasADi symbols (x 13, u 6)."""
    v, q, w = x[3:6], x[6:10], x[10:13]
    wx, wy, wz = w[0], w[1], w[2]
    omega = ca.vertcat(
        ca.horzcat(0, wz, -wy, wx),
        ca.horzcat(-wz, 0, wx, wy),
        ca.horzcat(wy, -wx, 0, wz),
        ca.horzcat(-wx, -wy, -wz, 0),
    )
    J = ca.DM(inertia)
    qdot = 0.5 * ca.mtimes(omega, q)
    wdot = (u[3:6] - ca.cross(w, J * w)) / J
    return ca.vertcat(v, u[0:3] / mass, qdot, wdot)


def _rk4_function(mass: float, inertia: np.ndarray) -> ca.Function:
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    h = ca.SX.sym("h")
    k1 = _continuous(x, u, mass, inertia)
    k2 = _continuous(x + 0.5 * h * k1, u, mass, inertia)
    k3 = _continuous(x + 0.5 * h * k2, u, mass, inertia)
    k4 = _continuous(x + h * k3, u, mass, inertia)
    return ca.Function("rk4", [x, u, h], [x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])


def _signed_distance_function() -> ca.Function:
    r = ca.SX.sym("r", 3)
    lo = ca.SX.sym("lo", 3)
    hi = ca.SX.sym("hi", 3)
    c, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    d = ca.fabs(r - c) - half
    dout = ca.fmax(d, 0)
    outside = ca.sqrt(ca.sumsqr(dout) + SD_EPS ** 2) - SD_EPS
    inside = ca.fmin(ca.mmax(d), 0)
    return ca.Function("sd", [r, lo, hi], [outside + inside])


class _Builder:
    """One NLP + IPOPT instance for a (robot, planar, N, number of obstacles) structure.

    Parameters ``p``: x_offset (13), x_scale (13), u_scale (6), dt, r_goal (3), q_goal (4), cost_scale,
    v_max, w_max, F_max, M_max, delta_goal, sin(attitude_tol / 2), then (lo, hi) per obstacle.
    """

    def __init__(self, mass: float, inertia: np.ndarray, N: int, n_obs: int):
        self.N, self.n_obs = N, n_obs
        t0 = time.perf_counter()
        Xs = ca.SX.sym("X", NX, N + 1)
        Us = ca.SX.sym("U", NU, N)
        n_p = 13 + 13 + 6 + 1 + 3 + 4 + 1 + 6 + 6 * n_obs
        p = ca.SX.sym("p", n_p)
        x_off, x_sc, u_sc = p[0:13], p[13:26], p[26:32]
        dt, r_goal, q_goal, cost_scale = p[32], p[33:36], p[36:40], p[40]
        v_max, w_max, f_max, m_max, pos_tol, sin_att = (p[41 + i] for i in range(6))
        obs = [(p[47 + 6 * j: 50 + 6 * j], p[50 + 6 * j: 53 + 6 * j]) for j in range(n_obs)]
        X = ca.repmat(x_off, 1, N + 1) + ca.repmat(x_sc, 1, N + 1) * Xs  # physical
        U = ca.repmat(u_sc, 1, N) * Us
        rk4 = _rk4_function(mass, inertia).map(N)
        nxt = rk4(X[:, :N], U, dt)
        # every constraint is normalised to O(1): defects in scaled units, norms over their limit squared
        g = [ca.vec((X[:, 1:] - nxt) / ca.repmat(x_sc, 1, N))]  # dynamics = 0
        names = [("dyn", NX * N)]
        rN, qN = X[0:3, N], X[6:10, N]
        g.append(ca.sumsqr(rN - r_goal) / pos_tol ** 2)
        names.append(("goal_pos", 1))
        qg_conj = ca.vertcat(-q_goal[0:3], q_goal[3])
        att_vec = _left_matrix_sym(qg_conj)[0:3, :] @ qN
        g.append(ca.sumsqr(att_vec) / sin_att ** 2)
        names.append(("goal_att", 1))
        g.append(att_vec / sin_att)  # only bounded in the diagnostic terminal="box" mode
        names.append(("goal_att_box", 3))
        g.append(ca.sum1(X[3:6, 1:] ** 2).T / v_max ** 2)
        names.append(("speed", N))
        g.append(ca.sum1(X[10:13, 1:] ** 2).T / w_max ** 2)
        names.append(("rate", N))
        g.append(ca.sum1(U[0:3, :] ** 2).T / f_max ** 2)
        names.append(("force", N))
        g.append(ca.sum1(U[3:6, :] ** 2).T / m_max ** 2)
        names.append(("moment", N))
        if n_obs:
            sdf = _signed_distance_function().map(N)
            for lo, hi in obs:
                g.append(sdf(X[0:3, 1:], ca.repmat(lo, 1, N), ca.repmat(hi, 1, N)).T)
                names.append(("keep_out", N))
        cost = ca.sumsqr(U) * dt / cost_scale
        w = ca.vertcat(ca.vec(Xs), ca.vec(Us))
        nlp = {"x": w, "p": p, "f": cost, "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol("ipopt_peer", "ipopt", nlp, IPOPT_OPTIONS)
        self.g_layout = names
        self.build_time_s = time.perf_counter() - t0


def _left_matrix_sym(p):
    x, y, z, w = p[0], p[1], p[2], p[3]
    return ca.vertcat(ca.horzcat(w, -z, y, x), ca.horzcat(z, w, -x, y), ca.horzcat(-y, x, w, z),
                      ca.horzcat(-x, -y, -z, w))


_CACHE: dict[tuple, _Builder] = {}


def _builder(problem: PlanProblem) -> tuple[_Builder, float]:
    robot = problem.robot
    key = (robot.mass, tuple(robot.inertia.tolist()), problem.num_knots, len(problem.obstacles))
    if key in _CACHE:
        return _CACHE[key], 0.0
    b = _Builder(robot.mass, robot.inertia, problem.num_knots, len(problem.obstacles))
    _CACHE[key] = b
    return b, b.build_time_s


def _bounds(problem: PlanProblem, sc: Scaling, terminal: str) -> tuple[np.ndarray, np.ndarray]:
    """Variable bounds (scaled), in the order vec(X) (column-major: knot by knot), vec(U)."""
    N, env = problem.num_knots, problem.environment
    xlo = np.full((N + 1, NX), -np.inf)
    xhi = np.full((N + 1, NX), np.inf)
    keep = env.keep_in
    xlo[1:, 0:3], xhi[1:, 0:3] = keep.lo + problem.robot_radius, keep.hi - problem.robot_radius
    xlo[1:, 6:10], xhi[1:, 6:10] = -1.5, 1.5  # loose box on q: keeps IPOPT away from nonsense, never active
    if terminal == "box":  # planner_scp.scp.qp's inscribed cube of the goal ball
        half = problem.goal_position_tolerance / np.sqrt(3.0)
        xlo[N, 0:3] = np.maximum(xlo[N, 0:3], problem.goal.position - half)
        xhi[N, 0:3] = np.minimum(xhi[N, 0:3], problem.goal.position + half)
    xlo[N, 3:6], xhi[N, 3:6] = 0.0, 0.0
    xlo[N, 10:13], xhi[N, 10:13] = 0.0, 0.0
    ulo = np.full((N, NU), -np.inf)
    uhi = np.full((N, NU), np.inf)
    if env.planar:
        for idx, val in ((2, env.plane_z), (5, 0.0), (6, 0.0), (7, 0.0), (10, 0.0), (11, 0.0)):
            xlo[1:, idx], xhi[1:, idx] = val, val
        ulo[:, [2, 3, 4]], uhi[:, [2, 3, 4]] = 0.0, 0.0
    x0 = problem.start.as_vector()
    xlo[0], xhi[0] = x0, x0
    with np.errstate(invalid="ignore"):
        xlo_s, xhi_s = sc.scale_x(xlo), sc.scale_x(xhi)
    lbx = np.concatenate([xlo_s.ravel(), (ulo / sc.u_scale).ravel()])
    ubx = np.concatenate([xhi_s.ravel(), (uhi / sc.u_scale).ravel()])
    return lbx, ubx


def _constraint_bounds(problem: PlanProblem, layout, terminal: str) -> tuple[np.ndarray, np.ndarray]:
    upper = {"dyn": 0.0, "goal_pos": 1.0, "goal_att": 1.0, "speed": 1.0, "rate": 1.0, "force": 1.0, "moment": 1.0,
             "keep_out": np.inf, "goal_att_box": np.inf}
    lower = {"dyn": 0.0, "keep_out": problem.safe_distance}
    if terminal == "box":  # planner_scp.scp.qp's inscribed cube: each vector component within sin(tol/2)/sqrt(3)
        upper["goal_att_box"], lower["goal_att_box"] = 1 / np.sqrt(3.0), -1 / np.sqrt(3.0)
    lbg, ubg = [], []
    for name, n in layout:
        lbg.append(np.full(n, lower.get(name, -np.inf)))
        ubg.append(np.full(n, upper[name]))
    return np.concatenate(lbg), np.concatenate(ubg)


def solve(problem: PlanProblem, initial_guess: Trajectory | None = None, run_check: bool = True,
          terminal: str = "ball") -> PeerResult:
    """Solve ``problem`` with IPOPT from the cold guess (or ``initial_guess``).

    ``terminal="ball"`` (default) is the problem's own goal set: terminal position in the Euclidean ball of
    radius delta_goal, rotation angle to the goal at most the attitude tolerance. ``terminal="box"`` is a
    diagnostic: the inscribed cubes planner_scp.qp uses instead (|r_N - r_goal|_inf <= delta_goal / sqrt(3),
    each component of vec(q_goal^* (x) q_N) within sin(tol/2) / sqrt(3)), which separates the cost of
    that conservative terminal set from the solver's own accuracy.
    """
    if terminal not in ("ball", "box"):
        raise ValueError(f"terminal must be 'ball' or 'box', got {terminal!r}")
    b, build_time = _builder(problem)
    N = problem.num_knots
    sc = Scaling.for_problem(problem)
    guess = initial_guess if initial_guess is not None else cold_guess(problem)
    x_init = guess.x.copy()
    x_init[0] = problem.start.as_vector()
    w0 = np.concatenate([sc.scale_x(x_init).ravel(), (guess.u / sc.u_scale).ravel()])
    cost_scale = problem.limits.f_max ** 2 * problem.horizon_s
    lim = problem.limits
    p = [sc.x_offset, sc.x_scale, sc.u_scale, [problem.dt], problem.goal.position, problem.goal.orientation,
         [cost_scale], [lim.v_max, lim.w_max, lim.f_max, lim.m_max, problem.goal_position_tolerance,
                        math.sin(problem.goal_attitude_tolerance / 2)]]
    for box in problem.obstacles:
        p += [box.lo, box.hi]
    p = np.concatenate([np.asarray(a, dtype=float).ravel() for a in p])
    lbx, ubx = _bounds(problem, sc, terminal)
    lbg, ubg = _constraint_bounds(problem, b.g_layout, terminal)
    t0 = time.perf_counter()
    sol = b.solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t0
    stats = b.solver.stats()
    w = np.asarray(sol["x"]).ravel()
    xs = w[: NX * (N + 1)].reshape(N + 1, NX)
    us = w[NX * (N + 1):].reshape(N, NU)
    x = sc.unscale_x(xs)
    u = us * sc.u_scale
    traj = Trajectory(t=problem.times, x=x, u=u)
    status = str(stats.get("return_status", "unknown"))
    res = PeerResult(status=status, success=status in SUCCESS_STATUSES, cost=float(np.sum(u * u) * problem.dt),
                     wall_time_s=wall, build_time_s=build_time, iterations=int(stats.get("iter_count", -1)),
                     trajectory=traj)
    if run_check:
        rep = check(problem, traj)
        res.feasible, res.failures = rep.feasible, list(rep.failures)
    return res


def _attitude_error_check() -> None:
    """Self-test: the symbolic attitude error matches planner_scp.core.quaternion (run by ``__main__``)."""
    rng = np.random.default_rng(0)
    qg = rng.normal(size=4)
    qg /= np.linalg.norm(qg)
    qn = rng.normal(size=4)
    qn /= np.linalg.norm(qn)
    vec_np = (left_matrix(conjugate(qg)) @ qn)[:3]
    f = ca.Function("t", [], [_left_matrix_sym(ca.DM(conjugate(qg))) @ ca.DM(qn)])
    assert np.allclose(np.asarray(f()["o0"]).ravel()[:3], vec_np)


if __name__ == "__main__":
    import argparse

    from planner_scp.learning.offline.sampler import sample_problem

    ap = argparse.ArgumentParser(description="Solve one sampled problem with the IPOPT peer")
    ap.add_argument("--env", default="iss")
    ap.add_argument("--category", default="Obs_Seen")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("-N", type=int, default=50)
    ap.add_argument("--terminal", choices=("ball", "box"), default="ball")
    a = ap.parse_args()
    _attitude_error_check()
    s = sample_problem(a.env, a.category, a.seed, a.index, a.N)
    r = solve(s.problem, terminal=a.terminal)
    print(f"{s.problem.name} N={a.N} ({a.terminal}): {r.status} cost {r.cost:.6g} iters {r.iterations} "
          f"wall {r.wall_time_s:.3f}s build {r.build_time_s:.3f}s feasible {r.feasible} {r.failures}")
