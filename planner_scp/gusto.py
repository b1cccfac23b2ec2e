"""GuSTO (paper Algorithm 1) over the OSQP subproblem of :mod:`planner_scp.qp`.

Each iteration solves the convexified problem about the reference, then:

* trust-region test ``max_k |x_k - xr_k|_inf <= Delta`` (scaled state, the norm the QP uses);
  violated -> reject, ``omega <- gamma_fail omega``;
* model-accuracy ratio ``rho`` (below); ``rho > rho_1`` -> reject, ``Delta <- beta_fail Delta``;
* otherwise accept; ``Delta <- min(beta_succ Delta, Delta_0)`` if ``rho < rho_0``;
  ``omega <- omega_0`` if the true keep-out violation ``g_bar <= eps``, else ``gamma_fail omega``;
* ``omega > omega_max`` -> failure.

Converged when an accepted candidate with ``g_bar <= eps`` passes the independent feasibility
check and either its step is below ``convergence_tolerance`` or (flat optimum, e.g. nearly free
moments, or QPs that stop at OSQP's iteration cap at large N) its cost changed by less
than ``cost_tolerance`` relative to the previous accepted iterate while its summed true-dynamics
defect ``sum_k |psi(x_k,u_k) - x_{k+1}|`` (a bound on what an open-loop rollout drifts) is below
``dynamics_tolerance``. When accepted iterates start alternating between two points (a small step
that lands back by the iterate before last: QP solutions at OSQP's 1e-4 too inexact to resolve the
step), OSQP's tolerances are divided by 10, down to ``osqp_eps_min``; outside the paper's
algorithm, which assumes exact subproblem solutions.

Model-accuracy ratio (GuSTO, Bonalli et al. 2019, eq. 5, on the discrete model)::

    rho = (sum_k |psi(x_k,u_k) - psi_lin(x_k,u_k)| + omega max(P(x) - P_lin(x), 0))
          / (sum_k |Ad_k dx_k + Bd_k du_k| + J(u) + omega P_lin(x))

where ``psi_lin = psi(xr_k,ur_k) + Ad_k dx_k + Bd_k du_k`` with ``dx = x - xr``, ``du = u - ur``

with ``P`` the keep-out penalty sum ``sum max(d_safe - sd, 0) / 0.1 m`` (true and linearised), the
rest in scaled units. The keep-out term counts only where the truth is *worse* than the model: the
linearisation of :mod:`planner_scp.collision` under-estimates the signed distance everywhere,
so a candidate that turns out clearer of an obstacle than predicted is not an inaccurate
model (rejecting it would shrink the trust region for nothing); for box keep-outs the term is
zero and ``rho`` is the dynamics model error, the quantity the flight code measured. The true
map is evaluated once per candidate (for ``rho``); its Jacobians only when an accepted candidate
becomes the next reference (not for rejected or final candidates).

The first QP is warm-started with the guess and, by default (``dual_warm_start``), with the
multipliers that make the guess closest to stationary (:meth:`ConvexSubproblem.estimate_duals`),
or, with ``equality_start`` (the default up to ``equality_start_max_knots`` = 200 knots), from the
guess's equality-constrained Newton point (:meth:`ConvexSubproblem.equality_start`: the
least-effort trajectory that obeys the guess's linearised dynamics, with its KKT multipliers), for
every guess alike (from warm starts only it would credit the guess with what the ADMM start does:
``bench/README.md``, "Equality start from warm starts only"). Above 200 knots the start stops
paying (N = 400: cold -4.7 % QP iterations with 17 % of instances worse; N = 800: the cold start's
later QPs run into OSQP's cap), so there the multipliers are estimated instead;
after an accepted step (``dual_restart``) the new QP restarts from the last solution with its
multipliers re-estimated for the new linearisation, not the previous QP's (after a rejection only
bounds and costs change and OSQP keeps its iterate). The flight code started the first QP from
zero duals and kept OSQP's iterate across linearisations (both flags off).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from planner_scp.core.collision import linearize_keepouts
from planner_scp.core.dynamics import Q, R, discretize, rk4_step
from planner_scp.core.errors import ProblemError
from planner_scp.core.feasibility import check
from planner_scp.core.problem import PlanProblem
from planner_scp.core.result import IterationRecord, PlanResult, PlanStatus
from planner_scp.core.trajectory import Trajectory
from planner_scp.guesses import resolve_guess
from planner_scp.qp import KEEPOUT_SCALE, ConvexSubproblem, Linearization, QPStatus


@dataclass(frozen=True)
class GustoConfig:
    """GuSTO and OSQP parameters. Defaults follow Astrobee's flight ``ResetSCPParams``.

    ``rho_0``/``rho_1`` are the flight's 0.01 % and 5 % written as fractions.
    """

    max_iterations: int = 20  # SCP iteration cap (flight 2020: 20)
    trust_region_init: float = 100.0  # Delta_0, scaled state units
    penalty_init: float = 10.0  # omega_0 (flight: 1 on an unnormalised SI cost; 10 here, see README)
    penalty_max: float = 1e9  # omega_max
    rho_0: float = 1e-4
    rho_1: float = 0.05
    beta_succ: float = 2.0
    beta_fail: float = 0.1
    gamma_fail: float = 5.0
    constraint_tolerance: float = 5e-3  # eps on g_bar, metres of keep-out violation (clearance is 5 cm)
    convergence_tolerance: float = 1e-3  # accepted step (scaled max-norm) that counts as converged
    cost_tolerance: float = 1e-4  # ...or relative cost change between accepted iterates, with the
    dynamics_tolerance: float = 1e-3  # summed true-dynamics defect (scaled) below this
    trust_region_tolerance: float = 0.01  # relative slack of the trust-region test for inexact QP solutions
    osqp_max_iter: int = 4000  # per QP
    osqp_eps_abs: float = 1e-4
    osqp_eps_rel: float = 1e-4
    osqp_eps_min: float = 1e-6  # on a 2-cycle of accepted iterates both eps are divided by 10, down to this
    osqp_polish: bool = True  # polishing recovers a high-accuracy solution from a 1e-4 ADMM solve
    osqp_rho: float = 0.1
    osqp_adaptive_rho: bool = True
    dual_warm_start: bool = True  # first QP: multipliers estimated from the guess (qp.estimate_duals), else zero
    dual_restart: bool = True  # after an accepted step: multipliers re-estimated for the new linearisation
    equality_start: bool = True  # first QP: ADMM from the guess's equality-constrained Newton point (qp.equality_start)
    equality_start_max_knots: int = 200  # ...where N <= this (beyond it the start stops paying: bench/README.md)
    scale_variables: bool = True  # solve the QP in scaled, start-relative coordinates
    time_limit_s: float = 0.0  # wall-clock budget for the whole plan (0: none)
    check_feasibility: bool = True

    def __post_init__(self) -> None:
        checks = {
            "max_iterations": self.max_iterations >= 1, "trust_region_init": self.trust_region_init > 0,
            "penalty_init": self.penalty_init >= 1, "penalty_max": self.penalty_max > self.penalty_init,
            "rho_0": 0 < self.rho_0 < self.rho_1, "rho_1": self.rho_0 < self.rho_1 < 1,
            "beta_succ": self.beta_succ > 1, "beta_fail": 0 < self.beta_fail < 1, "gamma_fail": self.gamma_fail > 1,
            "constraint_tolerance": self.constraint_tolerance > 0,
            "trust_region_tolerance": 0 <= self.trust_region_tolerance < 1, "cost_tolerance": self.cost_tolerance >= 0,
            "dynamics_tolerance": self.dynamics_tolerance > 0, "convergence_tolerance": self.convergence_tolerance > 0,
            "osqp_max_iter": self.osqp_max_iter >= 1, "osqp_eps_abs": self.osqp_eps_abs >= 0,
            "equality_start_max_knots": self.equality_start_max_knots >= 0,
            "osqp_eps_rel": self.osqp_eps_rel >= 0, "osqp_eps_min": self.osqp_eps_min >= 0, "osqp_rho": self.osqp_rho > 0,
            "time_limit_s": self.time_limit_s >= 0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not ok or (isinstance(value, float) and not math.isfinite(value)):
                raise ProblemError(name, f"invalid value {value!r} (Algorithm 1 needs Delta_0 > 0, "
                                   "omega_max > omega_0 >= 1, 0 < rho_0 < rho_1 < 1, 0 < beta_fail < 1 < beta_succ, "
                                   "gamma_fail > 1)")

    def with_overrides(self, overrides: Mapping[str, Any], field_prefix: str = "") -> GustoConfig:
        """A copy with ``overrides`` applied; unknown names and wrong types raise ProblemError."""
        types = {f.name: f.type for f in fields(self)}
        values: dict[str, Any] = {}
        for key, value in dict(overrides).items():
            name = f"{field_prefix}.{key}" if field_prefix else key
            if key not in types:
                raise ProblemError(name, f"unknown solver parameter (known: {', '.join(sorted(types))})")
            kind = types[key]
            if kind == "bool":
                if not isinstance(value, bool):
                    raise ProblemError(name, f"expected true or false, got {value!r}")
            elif kind == "int":
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ProblemError(name, f"expected an integer, got {value!r}")
                value = int(value)
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                    raise ProblemError(name, f"expected a number, got {value!r}")
                value = float(value)
            values[key] = value
        try:
            return replace(self, **values)
        except ProblemError as exc:
            raise ProblemError(f"{field_prefix}.{exc.field}" if field_prefix else exc.field, exc.reason) from None

    def osqp_settings(self) -> dict[str, Any]:
        return {"eps_abs": self.osqp_eps_abs, "eps_rel": self.osqp_eps_rel, "max_iter": self.osqp_max_iter,
                "polishing": self.osqp_polish, "rho": self.osqp_rho, "adaptive_rho": self.osqp_adaptive_rho,
                "warm_starting": True, "verbose": False}

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _linearize(problem: PlanProblem, x: np.ndarray, u: np.ndarray,
               discrete: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> Linearization:
    psi, Ad, Bd = discrete if discrete is not None else discretize(x[:-1], u, problem.dt, problem.robot)
    sd, grad = linearize_keepouts(problem, x[1:, R])
    return Linearization(x_ref=x, u_ref=u, psi=psi, Ad=Ad, Bd=Bd, sd=sd, sd_grad=grad)


def control_cost(problem: PlanProblem, u: np.ndarray) -> float:
    """The objective ``sum_k u_k^T R u_k dt`` with R = I (N s^-1... units: N^2 s)."""
    return float(np.sum(u * u) * problem.dt)


def _keepout_violation(problem: PlanProblem, r: np.ndarray) -> tuple[float, np.ndarray]:
    """(g_bar = max violation, violations (K, n_obs)) of the true keep-out constraints."""
    if not problem.obstacles:
        return 0.0, np.zeros((r.shape[0], 0))
    v = np.stack([problem.safe_distance - box.signed_distance(r)[0] for box in problem.obstacles], axis=1)
    v = np.maximum(v, 0.0)
    return float(v.max()), v


def plan(problem: PlanProblem, config: GustoConfig | None = None, initial_guess: Any = "cold",
         callback: Callable[[IterationRecord], None] | None = None,
         should_stop: Callable[[], bool] | None = None) -> PlanResult:
    """Solve ``problem`` with GuSTO from ``initial_guess`` (a kind name, a Trajectory or a provider).

    ``callback`` receives an :class:`IterationRecord` after every SCP iteration; ``should_stop``
    is polled between iterations (returning True ends the plan with status ``cancelled``).
    Never raises on bad input: returns status ``invalid_input`` with the message instead.
    """
    t_start = time.perf_counter()
    base = PlanResult(status=PlanStatus.INVALID_INPUT, message="", problem_name=problem.name,
                      environment=problem.environment.name, limits=problem.limits.to_dict(),
                      robot_radius=problem.robot_radius, clearance=problem.clearance,
                      goal_tolerance={"position": problem.goal_position_tolerance,
                                      "attitude": problem.goal_attitude_tolerance})
    try:
        cfg = (config or GustoConfig()).with_overrides(problem.solver_overrides, field_prefix="solver")
        guess, guess_kind = resolve_guess(initial_guess, problem)
    except ProblemError as exc:
        base.message = str(exc)
        base.solve_time_s = time.perf_counter() - t_start
        return base
    base.initial_guess = guess_kind
    base.initial_trajectory = guess
    return _gusto(problem, cfg, guess, base, callback, should_stop, t_start)


def _gusto(problem: PlanProblem, cfg: GustoConfig, guess: Trajectory, res: PlanResult,
           callback, should_stop, t_start: float) -> PlanResult:
    x_ref = guess.x.copy()
    x_ref[0] = problem.start.as_vector()
    u_ref = guess.u.copy()
    delta, omega = cfg.trust_region_init, cfg.penalty_init
    lin = _linearize(problem, x_ref, u_ref)
    qp = ConvexSubproblem(problem, lin, delta, omega, cfg.osqp_settings(), cfg.scale_variables)
    equality = cfg.equality_start and problem.num_knots <= cfg.equality_start_max_knots
    used = qp.warm_start_from(x_ref, u_ref, estimate_duals=cfg.dual_warm_start, equality_start=equality)
    res.first_qp_start = "equality" if used else "guess"
    qp_time = qp.osqp_time_s
    qp.osqp_time_s = 0.0
    xs = qp.scaling.x_scale
    accepted_any = False
    converged = False
    status, message = PlanStatus.MAX_ITERATIONS, f"no convergence within {cfg.max_iterations} SCP iterations"
    g_ref, _ = _keepout_violation(problem, x_ref[:, R])
    cost_ref = math.nan
    report = last_report = None
    x_before = None  # the accepted iterate before x_ref: a 2-cycle returns to it
    eps = (cfg.osqp_eps_abs, cfg.osqp_eps_rel)
    for it in range(1, cfg.max_iterations + 1):
        if should_stop is not None and should_stop():
            status, message = PlanStatus.CANCELLED, "cancelled"
            break
        if cfg.time_limit_s and time.perf_counter() - t_start > cfg.time_limit_s:
            status, message = PlanStatus.MAX_ITERATIONS, f"time limit {cfg.time_limit_s:g} s reached after {it - 1} SCP iterations"
            break
        sol = qp.solve()
        qp_time += sol.osqp_time_s
        res.scp_iterations = it
        res.qp_iterations += sol.iterations
        if sol.status is QPStatus.INFEASIBLE:
            status, message = PlanStatus.INFEASIBLE, (f"convex subproblem {it} is infeasible: the goal cannot be reached "
                                                      "within the horizon under the limits and keep-in zone")
            _record(callback, res, it, False, "qp_failed", math.nan, delta, omega, math.nan, math.nan, math.nan, sol)
            break
        if sol.status is QPStatus.ERROR:
            status, message = PlanStatus.FAILED, f"OSQP failed on subproblem {it}"
            _record(callback, res, it, False, "qp_failed", math.nan, delta, omega, math.nan, math.nan, math.nan, sol)
            break
        x, u = sol.x, sol.u
        x[0] = problem.start.as_vector()
        step = float(np.max(np.abs((x - x_ref) / xs)))
        cost = control_cost(problem, u)
        g_bar, viol = _keepout_violation(problem, x[1:, R])
        rho = math.nan
        if step <= delta * (1 + cfg.trust_region_tolerance):
            psi = rk4_step(x[:-1], u, problem.dt, problem.robot)  # the true map (discretize's first output)
            rho = _accuracy_ratio(problem, lin, x, u, psi, viol, omega, xs, qp.cost_scale, cost)
            if rho > cfg.rho_1:
                reason, accepted = "accuracy", False
                delta_used, delta = delta, cfg.beta_fail * delta
            else:
                reason, accepted = "accepted", True
                delta_used = delta
                if rho < cfg.rho_0:
                    delta = min(cfg.beta_succ * delta, cfg.trust_region_init)
                omega_used = omega
                omega = cfg.penalty_init if g_bar <= cfg.constraint_tolerance else cfg.gamma_fail * omega
                cost_change = abs(cost - cost_ref) if accepted_any else math.inf
                if x_before is not None and _is_two_cycle(x, x_before, xs, step) and max(eps) > cfg.osqp_eps_min:
                    eps = tuple(max(e / 10.0, min(e, cfg.osqp_eps_min)) for e in eps)
                    qp.set_tolerance(*eps)
                x_before = x_ref
                x_ref, u_ref, g_ref, cost_ref = x, u, g_bar, cost
                accepted_any = True
                _record(callback, res, it, True, reason, rho, delta_used, omega_used, step, g_bar, cost, sol)
                defect = float(np.sum(np.linalg.norm((psi - x[1:]) / xs, axis=1)))
                flat = cost_change <= cfg.cost_tolerance * max(cost, 1e-9) and defect <= cfg.dynamics_tolerance
                small = step <= cfg.convergence_tolerance
                if g_bar <= cfg.constraint_tolerance and (small or flat):
                    report = (check(problem, Trajectory(t=problem.times, x=unit_quaternions(x), u=u))
                              if cfg.check_feasibility else None)
                    if report is None or report.feasible:
                        converged = True
                        break
                    last_report = report
        else:
            reason, accepted = "trust_region", False
            delta_used = delta
            omega = cfg.gamma_fail * omega
        if not accepted:
            _record(callback, res, it, False, reason, rho,
                    delta_used, omega if reason == "accuracy" else omega / cfg.gamma_fail, step, g_bar, cost, sol)
        if omega > cfg.penalty_max:
            status, message = PlanStatus.FAILED, (f"penalty weight omega exceeded omega_max = {cfg.penalty_max:g} after "
                                                  f"{it} SCP iterations (keep-out violation {g_ref:.3g} m)")
            break
        if accepted:  # the new reference's Jacobians only now: not for rejected or final candidates
            lin = _linearize(problem, x_ref, u_ref)
            qp.update(lin, delta, omega, estimate_duals=cfg.dual_restart)
        else:
            qp.update_weights(delta, omega, lin)
    traj = Trajectory(t=problem.times, x=unit_quaternions(x_ref), u=u_ref)
    res.trajectory = traj
    res.cost = control_cost(problem, u_ref)
    if converged:
        status, message = PlanStatus.SOLVED, f"converged in {res.scp_iterations} SCP iterations"
    elif not accepted_any and status is PlanStatus.MAX_ITERATIONS:
        message += " (no subproblem solution was accepted; the trajectory is the initial guess)"
    elif last_report is not None and status is PlanStatus.MAX_ITERATIONS:
        message += f"; the converged iterate {last_report.summary()}"
    if cfg.check_feasibility:
        if report is None or not converged:
            report = check(problem, traj)
        res.violations = report.violations
    res.status, res.message = status, message
    res.qp_time_s = qp_time
    res.solve_time_s = time.perf_counter() - t_start
    return res


#: a 2-cycle: an accepted step under TWO_CYCLE_STEP (scaled max-norm) that lands within TWO_CYCLE_RETURN
#: times its length of the iterate before last
TWO_CYCLE_STEP = 0.05
TWO_CYCLE_RETURN = 0.2


def _is_two_cycle(x: np.ndarray, x_before: np.ndarray, xs: np.ndarray, step: float) -> bool:
    """Accepted iterates alternating between two points: QP solutions too inexact to resolve the step.

    ``x`` is the new accepted iterate, ``step`` its distance from the last one, ``x_before`` the one
    before that, ``xs`` the state scale. Seen with OSQP at eps 1e-4 (validation ISS Long #12 from the
    pushed path, ``test_two_cycle``: small steps back and forth until the SCP iteration cap, where
    tighter QPs converge in 7 iterations); the remedy is a tighter QP tolerance, not a smaller trust
    region (the steps are accepted ones).
    """
    if step > TWO_CYCLE_STEP:
        return False
    back = float(np.max(np.abs((x - x_before) / xs)))
    return back <= TWO_CYCLE_RETURN * step


def unit_quaternions(x: np.ndarray) -> np.ndarray:
    """States with each knot's quaternion renormalised (as the flight code does after each solve).

    The QP enforces ``||q|| = 1`` only through the linearised kinematics, so an inexact ADMM solution
    lets the norm drift; the attitude it represents is unchanged by the scaling, and because the
    kinematics are linear in ``q`` the re-integrated motion is too.
    """
    out = np.array(x, dtype=float, copy=True)
    out[:, Q] /= np.linalg.norm(out[:, Q], axis=1, keepdims=True)
    return out


def _accuracy_ratio(problem: PlanProblem, lin: Linearization, x: np.ndarray, u: np.ndarray, psi_true: np.ndarray,
                    viol_true: np.ndarray, omega: float, xs: np.ndarray, cost_scale: float,
                    cost: float) -> float:
    dx = x[:-1] - lin.x_ref[:-1]
    du = u - lin.u_ref
    first_order = np.einsum("kij,kj->ki", lin.Ad, dx) + np.einsum("kij,kj->ki", lin.Bd, du)
    defect = float(np.sum(np.linalg.norm((psi_true - lin.psi - first_order) / xs, axis=1)))
    increment = float(np.sum(np.linalg.norm(first_order / xs, axis=1)))
    pen_true = pen_lin = 0.0
    if problem.obstacles:
        sd_lin = lin.sd + np.einsum("koi,ki->ko", lin.sd_grad, x[1:, R] - lin.x_ref[1:, R])
        pen_lin = float(np.sum(np.maximum(problem.safe_distance - sd_lin, 0.0))) / KEEPOUT_SCALE
        pen_true = float(np.sum(viol_true)) / KEEPOUT_SCALE
    num = defect + omega * max(pen_true - pen_lin, 0.0)
    den = increment + cost / cost_scale + omega * pen_lin
    if den <= 1e-12:
        return 0.0 if num <= 1e-12 else math.inf
    return num / den


def _record(callback, res: PlanResult, it: int, accepted: bool, reason: str, rho: float, delta: float, omega: float,
            step: float, g_bar: float, cost: float, sol) -> None:
    rec = IterationRecord(iteration=it, accepted=accepted, reason=reason, rho=float(rho), trust_region=float(delta),
                          penalty=float(omega), step=float(step), constraint_violation=float(g_bar), cost=float(cost),
                          qp_iterations=sol.iterations, qp_status=sol.status.name.lower(), qp_time_s=sol.osqp_time_s)
    res.history.append(rec)
    if callback is not None:
        callback(rec)
