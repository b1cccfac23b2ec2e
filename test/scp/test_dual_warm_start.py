"""Dual warm start: multipliers estimated from a primal point (qp.ConvexSubproblem.estimate_duals)."""

import numpy as np
import pytest

from planner_scp.core.result import PlanStatus
from planner_scp.guesses.cold import cold_guess
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan
from planner_scp.scp.linearization import linearize
from planner_scp.scp.qp.subproblem import ConvexSubproblem


def _solved_subproblem(problem):
    """The first subproblem of a cold plan, solved to high accuracy, and OSQP's (x, y)."""
    guess = cold_guess(problem)
    lin = linearize(problem, guess.x, guess.u)
    cfg = GustoConfig(osqp_eps_abs=1e-9, osqp_eps_rel=1e-9, osqp_max_iter=200000)
    qp = ConvexSubproblem(problem, lin, cfg.trust_region_init, cfg.penalty_init, cfg.osqp_settings())
    qp.warm_start_from(guess.x, guess.u, estimate_duals=False)
    qp.solve()
    res = qp.workspace.solver.solve(raise_error=False)
    return qp, res.x, res.y


@pytest.mark.parametrize("name", ["iss_translation", "iss_rotation", "iss_obstacle"])
def test_estimate_at_the_qp_optimum_recovers_its_multipliers(name, request):
    problem = request.getfixturevalue(name)
    qp, z, y_osqp = _solved_subproblem(problem)
    y = qp.estimate_duals(z)
    # stationarity P z + q + A^T y = 0 holds as well as with OSQP's own multipliers
    a = qp.matrix()
    grad = qp.values.P @ z + qp.values.q
    res_est = np.linalg.norm(grad + a.T @ y)
    res_osqp = np.linalg.norm(grad + a.T @ y_osqp)
    assert res_est <= max(10 * res_osqp, 1e-6 * np.linalg.norm(grad))
    # and the multipliers themselves agree where they matter (the dual is unique up to dependent rows)
    assert np.linalg.norm(a.T @ (y - y_osqp)) <= 1e-4 * max(np.linalg.norm(a.T @ y_osqp), 1.0)
    # signs follow OSQP's convention: y >= 0 only at an upper bound, y <= 0 only at a lower one
    az = a @ z
    assert np.all(y[az < qp.values.u - 1e-3] <= 1e-9) and np.all(y[az > qp.values.l + 1e-3] >= -1e-9)


def test_estimate_of_a_point_that_is_not_finite_falls_back_to_zero(iss_translation):
    qp, z, _ = _solved_subproblem(iss_translation)
    z = z.copy()
    z[3] = np.nan
    assert np.all(qp.estimate_duals(z) == 0.0)


@pytest.mark.parametrize("name", ["iss_rotation", "iss_obstacle"])
def test_dual_warm_start_from_the_solution_needs_a_fraction_of_the_admm_iterations(name, request):
    problem = request.getfixturevalue(name)
    cold = plan(problem, GustoConfig(dual_warm_start=False))
    assert cold.status is PlanStatus.SOLVED
    zero = plan(problem, GustoConfig(dual_warm_start=False), initial_guess=cold.trajectory)
    dual = plan(problem, GustoConfig(dual_warm_start=True), initial_guess=cold.trajectory)
    assert zero.status is PlanStatus.SOLVED and dual.status is PlanStatus.SOLVED
    # from the exact solution, zero duals cost OSQP hundreds of iterations; estimated ones almost none
    assert dual.qp_iterations * 4 <= zero.qp_iterations
    assert dual.cost == pytest.approx(cold.cost, rel=1e-3)


def test_dual_warm_start_is_a_solver_parameter(iss_obstacle):
    from planner_scp.core.errors import ProblemError

    assert GustoConfig().dual_warm_start is True
    with pytest.raises(ProblemError, match="dual_warm_start"):
        GustoConfig().with_overrides({"dual_warm_start": "yes"})
    res = plan(iss_obstacle, GustoConfig().with_overrides({"dual_warm_start": False}))
    assert res.status is PlanStatus.SOLVED
