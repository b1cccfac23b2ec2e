"""The interior-point fallback: Clarabel's solution of a subproblem, and plans that take it after OSQP's cap."""

import sys

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from independent_check import assert_feasible

from planner_scp.core.errors import ProblemError
from planner_scp.core.result import PlanStatus
from planner_scp.guesses.cold import cold_guess
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan
from planner_scp.scp.linearization import linearize
from planner_scp.scp.qp.interior_point import solve_interior_point
from planner_scp.scp.qp.subproblem import ConvexSubproblem


def _first_subproblem(problem):
    guess = cold_guess(problem)
    cfg = GustoConfig()
    lin = linearize(problem, guess.x, guess.u)
    return ConvexSubproblem(problem, lin, cfg.trust_region_init, cfg.penalty_init, cfg.osqp_settings())


def test_the_interior_point_solution_is_the_qps_kkt_point(iss_obstacle):
    """The first QP from a straight line through a box, solved by Clarabel: primal feasible, stationary
    with its multipliers in OSQP's signs, complementary, and OSQP at tight tolerances agrees."""
    pytest.importorskip("clarabel")
    qp = _first_subproblem(iss_obstacle)
    v, A = qp.values, qp.matrix()
    ip = solve_interior_point(v.P, v.q, A, v.l, v.u)
    assert ip.solved and ip.iterations > 0
    Az = A @ ip.z
    assert np.all(Az >= v.l - 1e-6) and np.all(Az <= v.u + 1e-6)
    P = sp.triu(v.P) + sp.triu(v.P, 1).T
    assert np.max(np.abs(P @ ip.z + v.q + A.T @ ip.y)) < 1e-5
    assert np.all(ip.y[Az < v.u - 1e-4] <= 1e-6) and np.all(ip.y[Az > v.l + 1e-4] >= -1e-6)
    ref = osqp.OSQP()
    ref.setup(sp.triu(v.P, format="csc"), v.q, A, v.l, v.u, eps_abs=1e-9, eps_rel=1e-9, max_iter=200000,
              polishing=True, verbose=False)
    exact = ref.solve(raise_error=False)
    assert ip.objective == pytest.approx(exact.info.obj_val, rel=1e-5)


def test_a_plan_takes_the_fallback_for_every_qp_osqp_leaves_at_its_cap(iss_obstacle):
    pytest.importorskip("clarabel")
    default = plan(iss_obstacle, GustoConfig())
    cap = 50  # OSQP checks termination every 25 iterations: QPs stop at 25 (solved) or at the cap
    capped = GustoConfig().with_overrides({"osqp_max_iter": cap, "equality_start": False, "newton_restart": False})
    res = plan(iss_obstacle, capped.with_overrides({"osqp_fallback": "clarabel"}))
    assert res.status is PlanStatus.SOLVED, res.message
    assert_feasible(iss_obstacle, res.trajectory)
    assert res.cost == pytest.approx(default.cost, rel=1e-3)
    at_cap = [h for h in res.history if h.qp_iterations >= cap]
    below = [h for h in res.history if h.qp_iterations < cap]
    assert at_cap and below  # both kinds of QP occur in this plan
    assert all(h.qp_solver == "clarabel" and h.qp_status == "solved" and h.fallback_iterations > 0 for h in at_cap)
    assert all(h.qp_solver == "osqp" and h.fallback_iterations == 0 for h in below)
    alone = plan(iss_obstacle, capped)  # the same caps without the fallback: ADMM's iterates only
    assert all(h.qp_solver == "osqp" for h in alone.history)


def test_a_failed_interior_point_solve_keeps_the_qp_unsolved(iss_obstacle):
    """A QP with a NaN in its data, one with no time left, one Clarabel finds infeasible: not solved,
    never raised; an infeasible one is reported by Clarabel's own status."""
    pytest.importorskip("clarabel")
    qp = _first_subproblem(iss_obstacle)
    v, A = qp.values, qp.matrix()
    q = v.q.copy()
    q[0] = np.nan
    assert solve_interior_point(v.P, q, A, v.l, v.u).status == "NonFiniteData"
    assert solve_interior_point(v.P, v.q, A, v.l, v.u, time_limit_s=0.0).status == "NoTimeLeft"
    lo, hi = v.l.copy(), v.u.copy()
    row = int(np.flatnonzero(np.abs(hi - lo) < 1e-12)[0])  # an equality row, made contradictory with a bound
    extra = sp.vstack([A, A[row]]).tocsc()
    lo, hi = np.r_[lo, hi[row] + 1.0], np.r_[hi, hi[row] + 2.0]
    bad = solve_interior_point(v.P, v.q, extra, lo, hi)
    assert not bad.solved and "Infeasible" in bad.status


def test_the_fallback_is_a_checked_setting(iss_obstacle, monkeypatch):
    with pytest.raises(ProblemError) as exc:
        GustoConfig().with_overrides({"osqp_fallback": "gurobi"})
    assert exc.value.field == "osqp_fallback"
    monkeypatch.setitem(sys.modules, "clarabel", None)  # as if the package were not installed
    res = plan(iss_obstacle, GustoConfig().with_overrides({"osqp_fallback": "clarabel"}))
    assert res.status is PlanStatus.INVALID_INPUT and "osqp_fallback" in res.message and "pip install" in res.message
    assert plan(iss_obstacle, GustoConfig()).solved  # without the fallback, clarabel is never needed
