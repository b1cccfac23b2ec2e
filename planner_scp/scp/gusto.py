"""GuSTO (paper Algorithm 1) over the OSQP subproblem of :mod:`planner_scp.scp.qp`.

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
linearisation of :mod:`planner_scp.core.collision` under-estimates the signed distance everywhere,
so a candidate that turns out clearer of an obstacle than predicted is not an inaccurate
model (rejecting it would shrink the trust region for nothing); for box keep-outs the term is
zero and ``rho`` is the dynamics model error, the quantity the flight code measured. The true
map is evaluated once per candidate (for ``rho``); its Jacobians only when an accepted candidate
becomes the next reference (not for rejected or final candidates).

Where ADMM starts each QP is chosen among candidates by how far each is from the QP's KKT conditions
in OSQP's own terms (:mod:`planner_scp.scp.qp.residual`), so a better guess never starts the solver
worse (a Newton point OSQP accepts at once ends the search: no start does better than its first
check). The first QP: the guess with the multipliers that make it closest to stationary
(:mod:`planner_scp.scp.qp.duals`; ``dual_warm_start``) or, with ``equality_start``, the QP's Newton
point from the guess (:mod:`planner_scp.scp.qp.newton_start`: its solution by dual active-set steps).
After an accepted step: OSQP's own iterate, the last solution with multipliers re-estimated for the
new linearisation (``dual_restart``) or, with ``newton_restart``, the new QP's Newton point from the
last solution and its multipliers. Where the Newton point is the QP's solution ADMM stops at its first
termination check. Every guess gets the same candidates. After a rejection only bounds and costs
change and OSQP keeps its iterate. The flight code started the first QP from zero duals and kept
OSQP's iterate across linearisations (``dual_warm_start``, ``dual_restart``, ``equality_start`` and
``newton_restart`` off).

A plan whose keep-out violation stops shrinking while the penalty weight climbs (``stall_iterations``
iterations with the violation above ``eps`` and down by less than STALL_DECREASE), or whose penalty
weight passes ``omega_max`` with a keep-out still violated, starts once more from ``stall_restart`` (the geometric path around the
keep-outs, by default) with the iterations and time it has left; outside the paper's algorithm. A
guess that goes round a box through a gap narrower than the safe distance (the network's detour under
the JEM's notch, say) is held there by the linearised keep-outs, no penalty weight opens the gap, and
the flight code failed there after omega_max. Iterations and times count both attempts; ``PlanResult.restart`` says
when it happened.

With ``coarse_start``, a guess with ``coarse_min_inside`` knots or more inside the keep-outs is first
solved on a grid ``coarse_factor`` times coarser (where that grid has at least ``coarse_min_knots``
knots), with half of ``max_iterations``, and the coarse solution, on the plan's grid, is its guess
for the iterations left (:func:`_coarse_start`); its iterations and time are the plan's, and the
stall restart is once per stage.

With ``lazy_trust_region`` the subproblem leaves its trust-region rows out until a solution leaves the
trust region: a convex QP whose solution satisfies the rows it was solved without is also the solution
with them, so the plan is the same, and ADMM's iterations are cheaper without a third of the rows; the
first solution that leaves the region is solved again with the rows, which stay in for the rest of the
plan (both solves count).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from planner_scp.core.dynamics import F, M, Q, R, V, W, rk4_step
from planner_scp.core.errors import ProblemError
from planner_scp.core.feasibility import FeasibilityReport, check
from planner_scp.core.problem import PlanProblem
from planner_scp.core.result import IterationRecord, PlanResult, PlanStatus
from planner_scp.core.trajectory import Trajectory
from planner_scp.guesses.resolve import on_grid, resolve_guess
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.linearization import Linearization, linearize
from planner_scp.scp.qp.assembly import KEEPOUT_SCALE
from planner_scp.scp.qp.interior_point import require_clarabel
from planner_scp.scp.qp.subproblem import ConvexSubproblem
from planner_scp.scp.qp.workspace import QPSolution, QPStatus
from planner_scp.scp.threads import blas_threads

#: a 2-cycle: an accepted step under TWO_CYCLE_STEP (scaled max-norm) that lands within TWO_CYCLE_RETURN
#: times its length of the iterate before last
TWO_CYCLE_STEP = 0.05
TWO_CYCLE_RETURN = 0.2
#: a row counts as inactive at a candidate this fraction inside its limit (norms, trust region) or this far
#: beyond the safe distance (keep-outs, in truth and linearised)
INACTIVE_FRACTION = 1e-3
INACTIVE_MARGIN_M = 1e-3
#: the state coordinates the subproblem's linearisation depends on (with the torques)
ATTITUDE = np.r_[Q, W]
#: stalled: the keep-out violation shrank by less than this fraction over ``stall_iterations`` iterations
STALL_DECREASE = 0.2


def control_cost(problem: PlanProblem, u: np.ndarray) -> float:
    """The objective ``sum_k u_k^T R u_k dt`` with R = I (N s^-1... units: N^2 s)."""
    return float(np.sum(u * u) * problem.dt)


def plan(problem: PlanProblem, config: GustoConfig | None = None, initial_guess: Any = "cold",
         callback: Callable[[IterationRecord], None] | None = None,
         should_stop: Callable[[], bool] | None = None) -> PlanResult:
    """Solve ``problem`` with GuSTO from ``initial_guess`` (a kind name, a Trajectory or a provider).

    ``callback`` receives an :class:`IterationRecord` after every SCP iteration; ``should_stop``
    is polled between iterations (returning True ends the plan with status ``cancelled``).
    Never raises on bad input: returns status ``invalid_input`` with the message instead.
    """
    t_start = time.perf_counter()
    base = _blank_result(problem)
    try:
        cfg = (config or GustoConfig()).with_overrides(problem.solver_overrides, field_prefix="solver")
        if cfg.osqp_fallback:
            require_clarabel()
        guess, guess_kind = resolve_guess(initial_guess, problem)
    except ProblemError as exc:
        base.message = str(exc)
        base.solve_time_s = time.perf_counter() - t_start
        return base
    base.initial_guess = guess_kind
    base.initial_trajectory = guess
    with blas_threads(cfg.blas_threads):
        coarse = _coarse_start(problem, cfg, guess, guess_kind, callback, should_stop, t_start)
        if coarse is None:
            return _gusto(problem, cfg, guess, base, callback, should_stop, t_start)
        return _after_coarse(problem, cfg, base, guess, coarse, callback, should_stop, t_start)


def _after_coarse(problem: PlanProblem, cfg: GustoConfig, base: PlanResult, guess: Trajectory,
                  coarse: tuple[PlanResult, Trajectory | None], callback, should_stop, t_start: float) -> PlanResult:
    """The plan after its coarse start, from the coarse solution (or its own guess where there is none),
    with the iterations ``max_iterations`` leaves; unless the coarse start was cancelled or used up the
    time limit, which end the plan there with that guess as its trajectory. Iteration numbers go on
    from the coarse start's, and its iterations, steps and solver time are added to the plan's."""
    first, fine_guess = coarse
    start = guess if fine_guess is None else fine_guess
    if should_stop is not None and should_stop():
        res = _unplanned(problem, cfg, base, start, PlanStatus.CANCELLED, "cancelled", t_start)
    elif cfg.time_limit_s and time.perf_counter() - t_start > cfg.time_limit_s:
        res = _unplanned(problem, cfg, base, start, PlanStatus.MAX_ITERATIONS,
                         f"time limit {cfg.time_limit_s:g} s reached in the coarse start", t_start)
    else:
        offset = first.scp_iterations
        renumbered = None if callback is None else (lambda rec: callback(replace(rec, iteration=rec.iteration + offset)))
        fine_cfg = cfg.with_overrides({"max_iterations": cfg.max_iterations - offset})
        res = _gusto(problem, fine_cfg, start, base, renumbered, should_stop, t_start)
        res.history = [replace(rec, iteration=rec.iteration + offset) for rec in res.history]
    if fine_guess is not None:
        res.message = res.message.replace("the trajectory is the initial guess",
                                          "the trajectory is the coarse start's on the plan's grid")
    res.coarse_knots = first.trajectory.num_knots if first.trajectory is not None else 0
    res.add_work(first)
    res.history = first.history + res.history
    if first.restart:
        res.restart = f"coarse start: {first.restart}" + (f"; {res.restart}" if res.restart else "")
    res.message += (f"; first a coarse start on {res.coarse_knots} knots: {first.status.value} in "
                    f"{first.scp_iterations} SCP iterations")
    return res


def _unplanned(problem: PlanProblem, cfg: GustoConfig, res: PlanResult, traj: Trajectory, status: PlanStatus,
               message: str, t_start: float) -> PlanResult:
    """``res`` ended before any SCP iteration on the plan's grid, with ``traj`` as its trajectory."""
    res.trajectory = Trajectory(t=problem.times, x=unit_quaternions(traj.x), u=traj.u)
    res.cost = control_cost(problem, traj.u)
    if cfg.check_feasibility:
        res.violations = check(problem, res.trajectory).violations
    res.status, res.message = status, message
    res.solve_time_s = time.perf_counter() - t_start
    return res


def _blank_result(problem: PlanProblem) -> PlanResult:
    """A result for ``problem`` with nothing solved yet."""
    return PlanResult(status=PlanStatus.INVALID_INPUT, message="", problem_name=problem.name,
                      environment=problem.environment.name, limits=problem.limits.to_dict(),
                      robot_radius=problem.robot_radius, clearance=problem.clearance,
                      goal_tolerance={"position": problem.goal_position_tolerance,
                                      "attitude": problem.goal_attitude_tolerance})


def _coarse_start(problem: PlanProblem, cfg: GustoConfig, guess: Trajectory, kind: str, callback, should_stop,
                  t_start: float) -> tuple[PlanResult, Trajectory | None] | None:
    """The coarse start (``GustoConfig.coarse_start``): where at least ``coarse_min_inside`` of the guess's
    knots are inside the keep-outs, the plan on a grid ``coarse_factor`` times coarser over the same
    horizon, from the guess on that grid, with half of ``max_iterations``; returns its result and the
    guess it gives the plan (its last reference on the plan's grid through the guess path, where it
    solved or ran out of iterations after accepted steps; else None), or None where the start does
    not apply.

    A first QP from a line through a box saturates its keep-out penalty over a long run of knots, which
    the Newton start resolves knot by knot (or gives up on, leaving ADMM at its iteration cap); on a
    grid ten times coarser that run is ten times shorter, and the plan's own QPs begin from a path
    around the box. A guess that only grazes a box (a short run) is cheaper to start from as it is: the
    coarse plan costs a few iterations of its own and the plan one or two more. Its iterations, steps
    and time count as the plan's."""
    n_coarse = math.ceil(problem.num_knots / cfg.coarse_factor)
    if not (cfg.coarse_start and problem.keep_outs and n_coarse >= cfg.coarse_min_knots and cfg.max_iterations >= 2):
        return None
    violations = _keepout_violation(problem, _signed_distances(problem, guess.x[:, R]))[1]
    if np.count_nonzero(violations.max(axis=1) > cfg.constraint_tolerance) < cfg.coarse_min_inside:
        return None
    coarse_problem = problem.with_knots(n_coarse)
    try:
        coarse_guess = on_grid(guess, kind, coarse_problem)
    except ProblemError:
        return None
    marked = None if callback is None else (lambda rec: callback(replace(rec, coarse=True)))
    blank = _blank_result(coarse_problem)
    blank.initial_guess = kind  # a stall restart from the plan's own kind of guess is no restart
    coarse_cfg = cfg.with_overrides({"max_iterations": cfg.max_iterations // 2})
    first = _gusto(coarse_problem, coarse_cfg, coarse_guess, blank, marked, should_stop, t_start)
    first.history = [replace(rec, coarse=True) for rec in first.history]
    fine_guess = None
    # a coarse plan that ran out of iterations after accepted steps is still nearer than the guess
    progressed = first.status is PlanStatus.MAX_ITERATIONS and any(rec.accepted for rec in first.history)
    if (first.solved or progressed) and first.trajectory is not None:
        try:
            fine_guess = on_grid(first.trajectory, "coarse", problem)
        except ProblemError:
            fine_guess = None
    return first, fine_guess


@dataclass
class _LoopState:
    """What Algorithm 1 carries from one SCP iteration to the next."""

    x_ref: np.ndarray  # the reference (last accepted iterate, or the guess)
    u_ref: np.ndarray
    lin: Linearization  # the subproblem's linearisation about it
    delta: float  # trust region Delta
    omega: float  # penalty weight omega
    g_ref: float  # true keep-out violation of the reference
    eps: tuple[float, float]  # OSQP's (eps_abs, eps_rel) now
    qp_time: float  # wall time inside the QP solvers so far
    cost_ref: float = math.nan
    x_before: np.ndarray | None = None  # the accepted iterate before x_ref: a 2-cycle returns to it
    qp_start: str = ""  # where ADMM begins the next QP (subproblem.warm_start_from / update)
    newton_steps: int = 0  # Newton-start steps of subproblems this plan has replaced, and their time
    newton_time_s: float = 0.0
    accepted_any: bool = False
    converged: bool = False
    status: PlanStatus = PlanStatus.MAX_ITERATIONS
    message: str = ""
    report: FeasibilityReport | None = None  # the check of the candidate that converged (or was last checked)
    last_report: FeasibilityReport | None = None  # a converged iterate that failed the check
    violation_log: list[float] = field(default_factory=list)  # g_ref after each iteration (stall test)


@dataclass
class _Candidate:
    """One subproblem solution judged against the reference (scaled step, true cost and violation)."""

    x: np.ndarray
    u: np.ndarray
    step: float
    cost: float
    g_bar: float
    violations: np.ndarray  # (N, n_obs) true keep-out violations of knots 1..N
    sd: np.ndarray  # (N, n_obs) their true signed distances
    rho: float = math.nan
    psi: np.ndarray | None = None  # the true discrete map at the candidate (when rho was computed)


def _subproblem(problem: PlanProblem, cfg: GustoConfig, lin: Linearization, delta: float, omega: float,
                trust_rows: bool, deadline: float) -> ConvexSubproblem:
    """The plan's convex subproblem about ``lin`` with the configuration's OSQP settings and fallback."""
    return ConvexSubproblem(problem, lin, delta, omega, cfg.osqp_settings(), cfg.scale_variables,
                            trust_rows=trust_rows, fallback=cfg.osqp_fallback, deadline=deadline)


def _start(problem: PlanProblem, cfg: GustoConfig, guess: Trajectory,
           deadline: float = math.inf) -> tuple[ConvexSubproblem, _LoopState]:
    """The reference from the guess, the first subproblem and its warm start (the state's ``qp_start``)."""
    x_ref = guess.x.copy()
    x_ref[0] = problem.start.as_vector()
    u_ref = guess.u.copy()
    delta, omega = cfg.trust_region_init, cfg.penalty_init
    lin = linearize(problem, x_ref, u_ref)
    qp = _subproblem(problem, cfg, lin, delta, omega, not cfg.lazy_trust_region, deadline)
    equality = cfg.equality_start and problem.num_knots <= cfg.equality_start_max_knots
    first_start = qp.warm_start_from(x_ref, u_ref, estimate_duals=cfg.dual_warm_start, equality_start=equality)
    qp_time = qp.take_osqp_time()
    g_ref = _keepout_violation(problem, _signed_distances(problem, x_ref[:, R]))[0]
    state = _LoopState(x_ref=x_ref, u_ref=u_ref, lin=lin, delta=delta, omega=omega, g_ref=g_ref,
                       eps=(cfg.osqp_eps_abs, cfg.osqp_eps_rel), qp_time=qp_time, qp_start=first_start,
                       message=f"no convergence within {cfg.max_iterations} SCP iterations")
    return qp, state


def _gusto(problem: PlanProblem, cfg: GustoConfig, guess: Trajectory, res: PlanResult,
           callback, should_stop, t_start: float) -> PlanResult:
    qp, st = _start(problem, cfg, guess, t_start + cfg.time_limit_s if cfg.time_limit_s else math.inf)
    res.first_qp_start = st.qp_start
    xs = qp.scaling.x_scale
    for it in range(1, cfg.max_iterations + 1):
        if _interrupted(cfg, st, should_stop, t_start, it):
            break
        sol = qp.solve()
        if not qp.layout.trust_rows and _outside_trust_region(problem, st, sol, xs, cfg):
            # the subproblem without trust-region rows equals the one with them only where its solution
            # stays inside the trust region: from here on the rows are in (see GustoConfig.lazy_trust_region)
            st.qp_time += sol.osqp_time_s
            res.qp_iterations += sol.iterations
            st.newton_steps += qp.newton_steps
            st.newton_time_s += qp.newton_time_s
            qp = _with_trust_rows(problem, cfg, st, sol, qp.deadline)
            sol = qp.solve()
        st.qp_time += sol.osqp_time_s
        res.scp_iterations = it
        res.qp_iterations += sol.iterations
        if _qp_failed(st, sol, it):
            _record(callback, res, it, False, "qp_failed", math.nan, st.delta, st.omega, math.nan, math.nan,
                    math.nan, sol, st.qp_start)
            break
        cand = _candidate(problem, st, sol, xs)
        accepted = False
        if cand.step <= st.delta * (1 + cfg.trust_region_tolerance):
            cand.psi = rk4_step(cand.x[:-1], cand.u, problem.dt, problem.robot)  # the true map (discretize's first output)
            cand.rho = _accuracy_ratio(problem, st.lin, cand.x, cand.u, cand.psi, cand.violations, st.omega, xs,
                                       qp.cost_scale, cand.cost)
            if cand.rho <= cfg.rho_1:
                accepted = True
                delta_used, omega_used, cost_change = _accept(cfg, st, cand, qp, xs)
                _record(callback, res, it, True, "accepted", cand.rho, delta_used, omega_used, cand.step,
                        cand.g_bar, cand.cost, sol, st.qp_start)
                fixed = cfg.stop_at_fixed_point and _linearisation_fixed(problem, cfg, st, cand, sol, xs,
                                                                            qp.scaling.u_scale)
                if (fixed or _at_optimum(cfg, cand, cost_change, xs)) and _passes_check(problem, cfg, st, cand):
                    st.converged = True
                    break
        if not accepted:
            reason = "accuracy" if cand.psi is not None else "trust_region"
            delta_used, omega_used = _reject(cfg, st, reason)
            _record(callback, res, it, False, reason, cand.rho, delta_used, omega_used, cand.step, cand.g_bar,
                    cand.cost, sol, st.qp_start)
        st.violation_log.append(st.g_ref)
        blown = st.omega > cfg.penalty_max
        if (blown or _stalled(cfg, st)) and st.g_ref > cfg.constraint_tolerance and it < cfg.max_iterations:
            restarted = _restart(problem, cfg, st, qp, res, it)
            if restarted is not None:
                qp, st = restarted
                continue
        if blown:
            st.status, st.message = PlanStatus.FAILED, (
                f"penalty weight omega exceeded omega_max = {cfg.penalty_max:g} after "
                f"{it} SCP iterations (keep-out violation {st.g_ref:.3g} m)")
            break
        if accepted:  # the new reference's Jacobians only now: not for rejected or final candidates
            st.lin = linearize(problem, st.x_ref, st.u_ref)
            st.qp_start = qp.update(st.lin, st.delta, st.omega, estimate_duals=cfg.dual_restart,
                                    newton=cfg.newton_restart)
        else:
            qp.update_weights(st.delta, st.omega, st.lin)
            st.qp_start = "kept"
    res.newton_steps = st.newton_steps + qp.newton_steps
    res.newton_time_s = st.newton_time_s + qp.newton_time_s
    return _finish(problem, cfg, st, res, t_start)


def _stalled(cfg: GustoConfig, st: _LoopState) -> bool:
    """The last ``stall_iterations`` iterations all kept a keep-out violation, with the penalty raised,
    and the violation shrank by less than STALL_DECREASE of what it was before them: the linearisation
    keeps pushing the path against the same face (a gap too narrow to pass, say), which more penalty
    weight does not open."""
    k = cfg.stall_iterations
    log = st.violation_log
    if len(log) <= k or st.omega <= cfg.penalty_init:
        return False
    recent = log[-k:]
    return min(recent) > cfg.constraint_tolerance and log[-1] > (1.0 - STALL_DECREASE) * log[-k - 1]


def _restart(problem: PlanProblem, cfg: GustoConfig, st: _LoopState, qp: ConvexSubproblem, res: PlanResult,
             it: int) -> tuple[ConvexSubproblem, _LoopState] | None:
    """Start a stalled (or blown-up) plan once more from ``cfg.stall_restart``, keeping its iteration
    count, clock and OSQP time; None where the restart is off, spent, the plan's own guess or unbuildable."""
    kind = cfg.stall_restart
    if not kind or res.restart or res.initial_guess.split(":")[-1] == kind:
        return None
    try:
        guess, _ = resolve_guess(kind, problem)
    except ProblemError:
        return None
    res.restart = (f"{kind} after SCP iteration {it} (keep-out violation {st.g_ref:.3g} m, "
                   f"penalty weight {st.omega:.3g})")
    new_qp, new_st = _start(problem, cfg, guess, qp.deadline)
    new_st.qp_time += st.qp_time
    new_st.newton_steps = st.newton_steps + qp.newton_steps
    new_st.newton_time_s = st.newton_time_s + qp.newton_time_s
    return new_qp, new_st


def _outside_trust_region(problem: PlanProblem, st: _LoopState, sol: QPSolution, xs: np.ndarray,
                          cfg: GustoConfig) -> bool:
    """A solution of the subproblem without trust-region rows that leaves the trust region."""
    if sol.status in (QPStatus.INFEASIBLE, QPStatus.ERROR):
        return False
    x = sol.x.copy()
    x[0] = problem.start.as_vector()
    return float(np.max(np.abs((x - st.x_ref) / xs))) > st.delta * (1 + cfg.trust_region_tolerance)


def _with_trust_rows(problem: PlanProblem, cfg: GustoConfig, st: _LoopState, sol: QPSolution,
                     deadline: float) -> ConvexSubproblem:
    """The subproblem with its trust-region rows, about the current reference, warm-started from ``sol``."""
    qp = _subproblem(problem, cfg, st.lin, st.delta, st.omega, True, deadline)
    if st.eps != (cfg.osqp_eps_abs, cfg.osqp_eps_rel):
        qp.set_tolerance(*st.eps)
    st.qp_start = qp.warm_start_from(sol.x, sol.u, estimate_duals=cfg.dual_warm_start,
                                     equality_start=cfg.equality_start)
    return qp


def _interrupted(cfg: GustoConfig, st: _LoopState, should_stop, t_start: float, it: int) -> bool:
    """Cancelled, or out of time before iteration ``it`` (the state's status says which)."""
    if should_stop is not None and should_stop():
        st.status, st.message = PlanStatus.CANCELLED, "cancelled"
        return True
    if cfg.time_limit_s and time.perf_counter() - t_start > cfg.time_limit_s:
        st.status, st.message = (PlanStatus.MAX_ITERATIONS,
                                 f"time limit {cfg.time_limit_s:g} s reached after {it - 1} SCP iterations")
        return True
    return False


def _qp_failed(st: _LoopState, sol: QPSolution, it: int) -> bool:
    """An infeasible subproblem or an OSQP error ends the plan (the state's status says which)."""
    if sol.status is QPStatus.INFEASIBLE:
        st.status, st.message = PlanStatus.INFEASIBLE, (f"convex subproblem {it} is infeasible: the goal cannot be "
                                                        "reached within the horizon under the limits and keep-in zone")
        return True
    if sol.status is QPStatus.ERROR:
        st.status, st.message = PlanStatus.FAILED, f"OSQP failed on subproblem {it}"
        return True
    return False


def _candidate(problem: PlanProblem, st: _LoopState, sol: QPSolution, xs: np.ndarray) -> _Candidate:
    x, u = sol.x, sol.u
    x[0] = problem.start.as_vector()
    step = float(np.max(np.abs((x - st.x_ref) / xs)))
    cost = control_cost(problem, u)
    sd = _signed_distances(problem, x[1:, R])
    g_bar, viol = _keepout_violation(problem, sd)
    return _Candidate(x=x, u=u, step=step, cost=cost, g_bar=g_bar, violations=viol, sd=sd)


def _accept(cfg: GustoConfig, st: _LoopState, cand: _Candidate, qp: ConvexSubproblem,
            xs: np.ndarray) -> tuple[float, float, float]:
    """Algorithm 1's updates on acceptance; the candidate becomes the reference.

    Returns the Delta and omega the QP was solved with and the cost change from the previous
    accepted iterate (inf for the first). On a 2-cycle, OSQP's tolerances are tightened.
    """
    delta_used = st.delta
    if cand.rho < cfg.rho_0:
        st.delta = min(cfg.beta_succ * st.delta, cfg.trust_region_init)
    omega_used = st.omega
    st.omega = cfg.penalty_init if cand.g_bar <= cfg.constraint_tolerance else cfg.gamma_fail * st.omega
    cost_change = abs(cand.cost - st.cost_ref) if st.accepted_any else math.inf
    if st.x_before is not None and _is_two_cycle(cand.x, st.x_before, xs, cand.step) and max(st.eps) > cfg.osqp_eps_min:
        st.eps = tuple(max(e / 10.0, min(e, cfg.osqp_eps_min)) for e in st.eps)
        qp.set_tolerance(*st.eps)
    st.x_before = st.x_ref
    st.x_ref, st.u_ref, st.g_ref, st.cost_ref = cand.x, cand.u, cand.g_bar, cand.cost
    st.accepted_any = True
    return delta_used, omega_used, cost_change


def _reject(cfg: GustoConfig, st: _LoopState, reason: str) -> tuple[float, float]:
    """Algorithm 1's updates on rejection: an inaccurate model shrinks the trust region, a step outside
    it raises the penalty. Returns the Delta and omega the QP was solved with."""
    delta_used = st.delta
    if reason == "accuracy":
        st.delta = cfg.beta_fail * st.delta
        return delta_used, st.omega
    st.omega = cfg.gamma_fail * st.omega
    return delta_used, st.omega / cfg.gamma_fail


def _true_defect(cand: _Candidate, xs: np.ndarray) -> float:
    """Summed scaled defect of a candidate (with ``psi``) against the true discrete dynamics."""
    return float(np.sum(np.linalg.norm((cand.psi - cand.x[1:]) / xs, axis=1)))


def _at_optimum(cfg: GustoConfig, cand: _Candidate, cost_change: float, xs: np.ndarray) -> bool:
    """An accepted candidate clear of the keep-outs whose step is small or whose optimum is flat."""
    flat = cost_change <= cfg.cost_tolerance * max(cand.cost, 1e-9) and _true_defect(cand, xs) <= cfg.dynamics_tolerance
    small = cand.step <= cfg.convergence_tolerance
    return cand.g_bar <= cfg.constraint_tolerance and (small or flat)


def _linearisation_fixed(problem: PlanProblem, cfg: GustoConfig, st: _LoopState, cand: _Candidate,
                         sol: QPSolution, xs: np.ndarray, us: np.ndarray) -> bool:
    """The subproblem about the accepted candidate would return the candidate: converged already.

    The subproblem depends on its reference only through the attitude (``q``, ``w``) and torques
    ``M`` (the translational dynamics are linear, their discretisation exact), the keep-outs'
    tangent planes, the norm polytopes' tangent rows and the trust region's centre. Where the
    candidate's ``q``, ``w`` and ``M`` equal the reference's (scaled max-norm under
    ``convergence_tolerance``), OSQP solved the QP to its tolerance, the true dynamics hold, and the
    trust region, every keep-out and every norm row are inactive at the candidate with a margin (in
    this subproblem and in the next, so their multipliers are zero in both), the candidate satisfies
    the next subproblem's KKT conditions, and that subproblem is convex: the next iteration would
    only confirm it. A converged plan stops one iteration early; a TransOnly move converges in one.
    """
    lin = st.lin
    if sol.status is not QPStatus.SOLVED or cand.psi is None or cand.step > (1.0 - INACTIVE_FRACTION) * st.delta:
        return False
    att = max(float(np.max(np.abs((cand.x[:, ATTITUDE] - lin.x_ref[:, ATTITUDE]) / xs[ATTITUDE]))),
              float(np.max(np.abs((cand.u[:, M] - lin.u_ref[:, M]) / us[M]))))
    if att > cfg.convergence_tolerance:
        return False
    if _true_defect(cand, xs) > cfg.dynamics_tolerance:
        return False
    lim = problem.limits
    for values, limit in ((cand.x[1:, V], lim.v_max), (cand.x[1:, W], lim.w_max), (cand.u[:, F], lim.f_max),
                          (cand.u[:, M], lim.m_max)):
        if float(np.max(np.linalg.norm(values, axis=1))) > (1.0 - INACTIVE_FRACTION) * limit:
            return False
    if problem.keep_outs:
        sd_lin = _linearised_sd(lin, cand.x)
        if float(min(cand.sd.min(), sd_lin.min())) < problem.safe_distance + INACTIVE_MARGIN_M:
            return False
    return True


def _passes_check(problem: PlanProblem, cfg: GustoConfig, st: _LoopState, cand: _Candidate) -> bool:
    """The independent feasibility check of a converged candidate (kept in the state either way)."""
    st.report = (check(problem, Trajectory(t=problem.times, x=unit_quaternions(cand.x), u=cand.u))
                 if cfg.check_feasibility else None)
    if st.report is None or st.report.feasible:
        return True
    st.last_report = st.report
    return False


def _finish(problem: PlanProblem, cfg: GustoConfig, st: _LoopState, res: PlanResult, t_start: float) -> PlanResult:
    """The result: the last reference as the trajectory, status and message, the final check."""
    traj = Trajectory(t=problem.times, x=unit_quaternions(st.x_ref), u=st.u_ref)
    res.trajectory = traj
    res.cost = control_cost(problem, st.u_ref)
    status, message = st.status, st.message
    if st.converged:
        status, message = PlanStatus.SOLVED, f"converged in {res.scp_iterations} SCP iterations"
    elif not st.accepted_any and status is PlanStatus.MAX_ITERATIONS:
        message += " (no subproblem solution was accepted; the trajectory is the initial guess)"
    elif st.last_report is not None and status is PlanStatus.MAX_ITERATIONS:
        message += f"; the converged iterate {st.last_report.summary()}"
    if res.restart:
        message += f"; restarted from {res.restart}"
    if cfg.check_feasibility:
        report = st.report
        if report is None or not st.converged:
            report = check(problem, traj)
        res.violations = report.violations
    res.status, res.message = status, message
    res.qp_time_s = st.qp_time
    res.solve_time_s = time.perf_counter() - t_start
    return res


def _signed_distances(problem: PlanProblem, r: np.ndarray) -> np.ndarray:
    """(K, n_obs) true signed distances of positions ``r`` to the keep-outs."""
    if not problem.keep_outs:
        return np.zeros((r.shape[0], 0))
    return np.stack([box.signed_distance(r)[0] for box in problem.keep_outs], axis=1)


def _keepout_violation(problem: PlanProblem, sd: np.ndarray) -> tuple[float, np.ndarray]:
    """(g_bar = max violation, violations (K, n_obs)) of the true keep-out constraints, from their signed
    distances ``sd``."""
    if not problem.keep_outs:
        return 0.0, sd
    v = np.maximum(problem.safe_distance - sd, 0.0)
    return float(v.max()), v


def _linearised_sd(lin: Linearization, x: np.ndarray) -> np.ndarray:
    """(N, n_obs) the keep-outs' signed distances at the positions of ``x``'s knots 1..N, linearised about
    the reference."""
    return lin.sd + np.einsum("koi,ki->ko", lin.sd_grad, x[1:, R] - lin.x_ref[1:, R])


def _is_two_cycle(x: np.ndarray, x_before: np.ndarray, xs: np.ndarray, step: float) -> bool:
    """Accepted iterates alternating between two points: QP solutions too inexact to resolve the step.

    ``x`` is the new accepted iterate, ``step`` its distance from the last one, ``x_before`` the one
    before that, ``xs`` the state scale. Seen with OSQP at eps 1e-4 (``test_two_cycle``: small steps
    back and forth until the SCP iteration cap, where tighter QPs converge); the remedy is a tighter QP
    tolerance, not a smaller trust region (the steps are accepted ones).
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
    if problem.keep_outs:
        sd_lin = _linearised_sd(lin, x)
        pen_lin = float(np.sum(np.maximum(problem.safe_distance - sd_lin, 0.0))) / KEEPOUT_SCALE
        pen_true = float(np.sum(viol_true)) / KEEPOUT_SCALE
    num = defect + omega * max(pen_true - pen_lin, 0.0)
    den = increment + cost / cost_scale + omega * pen_lin
    if den <= 1e-12:
        return 0.0 if num <= 1e-12 else math.inf
    return num / den


def _record(callback, res: PlanResult, it: int, accepted: bool, reason: str, rho: float, delta: float, omega: float,
            step: float, g_bar: float, cost: float, sol, qp_start: str) -> None:
    rec = IterationRecord(iteration=it, accepted=accepted, reason=reason, rho=float(rho), trust_region=float(delta),
                          penalty=float(omega), step=float(step), constraint_violation=float(g_bar), cost=float(cost),
                          qp_iterations=sol.iterations, qp_status=sol.status.name.lower(), qp_time_s=sol.osqp_time_s,
                          qp_start=qp_start, qp_solver=sol.solver, fallback_iterations=sol.fallback_iterations)
    res.history.append(rec)
    if callback is not None:
        callback(rec)
