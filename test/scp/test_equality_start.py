"""Equality-constrained start of the first QP (scp.qp.equality_start, GustoConfig.equality_start)."""

from pathlib import Path

import numpy as np
import pytest

from planner_scp.core.dynamics import NX
from planner_scp.core.result import PlanStatus
from planner_scp.files.problem_file import load_problem
from planner_scp.guesses.cold import cold_guess
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan
from planner_scp.scp.linearization import linearize
from planner_scp.scp.qp.equality_start import goal_polytope_vertex, goal_vertex
from planner_scp.scp.qp.polytopes import BALL_DIRECTIONS
from planner_scp.scp.qp.subproblem import ConvexSubproblem

ROOT = Path(__file__).resolve().parents[2]
OSQP_CHECK_INTERVAL = 25  # OSQP's default check_termination: iteration counts come in steps of it


@pytest.fixture
def granite_rotation():
    """Planar: the equality rows include the plane's fixed coordinates next to the attitude rows."""
    return load_problem(ROOT / "config" / "problems" / "granite_rotation.yaml")


def _first_subproblem(problem, guess):
    cfg = GustoConfig()
    lin = linearize(problem, guess.x, guess.u)
    qp = ConvexSubproblem(problem, lin, cfg.trust_region_init, cfg.penalty_init, cfg.osqp_settings())
    z = qp.variables_from(guess.x, guess.u)
    return qp, z


@pytest.mark.parametrize("name", ["iss_translation", "iss_rotation", "iss_obstacle", "granite_rotation"])
def test_start_obeys_the_equality_rows_and_ends_on_the_goal_ball(name, request):
    problem = request.getfixturevalue(name)
    qp, z = _first_subproblem(problem, cold_guess(problem))
    z_eq, y = qp.equality_start(z)
    a = qp.matrix()
    az = a @ z_eq
    fixed = (qp.values.u - qp.values.l) <= 1e-12 * (1.0 + np.abs(qp.values.l))
    assert np.max(np.abs(az[fixed] - qp.values.l[fixed])) < 1e-6  # dynamics, initial state, terminal rest, planar
    assert np.max(np.abs(az[fixed] - qp.values.l[fixed])) < 1e-3 * np.max(np.abs(a @ z - qp.values.l)[fixed])  # the guess does not
    # the terminal position leaves the goal (where the guess ends) for a vertex of the goal ball's polytope
    rows = qp.layout.row_blocks["goal_ball"]
    assert np.all(az[rows] <= qp.values.u[rows] + 1e-7)
    assert np.count_nonzero(az[rows] >= qp.values.u[rows] - 1e-7) >= (2 if name.startswith("granite") else 3)
    r_n = slice(NX * qp.layout.N, NX * qp.layout.N + 3)
    assert not np.allclose(z_eq[r_n], z[r_n], atol=1e-7)
    assert np.all(z_eq[qp.layout.off_tr:] == pytest.approx(0.0, abs=1e-7))  # no slack
    # stationarity of the controls: the effort is the least the dynamics allow (cost gradient in the rows' span)
    grad = qp.values.P @ z_eq + qp.values.q + a.T @ y
    u = slice(qp.layout.off_u, qp.layout.off_tr)
    assert np.linalg.norm(grad[u]) < 1e-5 * max(np.linalg.norm((qp.values.P @ z_eq)[u]), 1e-12) + 1e-9
    # the terminal multiplier sits on the goal-ball rows, with OSQP's sign for upper bounds
    ball = y[qp.layout.row_blocks["goal_ball"]]
    assert np.all(ball >= 0.0) and np.linalg.norm(BALL_DIRECTIONS.T @ ball) > 0.0


@pytest.mark.parametrize("name", ["iss_rotation", "iss_obstacle"])
def test_at_the_qp_solution_the_start_is_that_solution(name, request):
    """Held active rows: from the QP's own solution the Newton point does not move (the plain EQP would)."""
    problem = request.getfixturevalue(name)
    guess = cold_guess(problem)
    qp, _ = _first_subproblem(problem, guess)
    tight = GustoConfig(osqp_eps_abs=1e-9, osqp_eps_rel=1e-9, osqp_max_iter=200000)
    exact = ConvexSubproblem(problem, linearize(problem, guess.x, guess.u), tight.trust_region_init,
                             tight.penalty_init, tight.osqp_settings())
    exact.warm_start_from(guess.x, guess.u)
    res = exact.workspace.solver.solve(raise_error=False)
    z_eq, y = qp.equality_start(res.x)
    assert np.max(np.abs(z_eq - res.x)) < 1e-3 * max(np.max(np.abs(res.x)), 1.0)
    a = qp.matrix()
    assert np.linalg.norm(a.T @ (y - res.y)) <= 1e-2 * max(np.linalg.norm(a.T @ res.y), 1.0)


@pytest.fixture
def iss_translation_file():
    return load_problem(ROOT / "config" / "problems" / "iss_translation.yaml")


@pytest.mark.parametrize("name", ["iss_translation_file", "iss_rotation", "granite_rotation"])
def test_from_the_guess_the_multipliers_are_the_first_qps(name, request):
    """Away from the QP's solution too: where the first QP's solution ends (the goal ball's vertex, the
    faces of the terminal attitude's box) is found before ADMM runs, so without a box in the way the
    start is the QP's solution and its multipliers, not a least-squares guess at them (a straight line
    through a box holds keep-out rows the QP's solution leaves: there the start is only nearer)."""
    problem = request.getfixturevalue(name)
    guess = cold_guess(problem)
    tight = GustoConfig(osqp_eps_abs=1e-9, osqp_eps_rel=1e-9, osqp_max_iter=200000)
    qp = ConvexSubproblem(problem, linearize(problem, guess.x, guess.u), tight.trust_region_init,
                          tight.penalty_init, tight.osqp_settings())
    qp.warm_start_from(guess.x, guess.u)
    exact = qp.workspace.solver.solve(raise_error=False)
    z = qp.variables_from(guess.x, guess.u)
    z_eq, y = qp.equality_start(z)
    assert np.max(np.abs(z_eq - exact.x)) < 1e-3 * max(np.max(np.abs(exact.x)), 1.0)
    a = qp.matrix()
    size = np.linalg.norm(a.T @ exact.y)
    error = np.linalg.norm(a.T @ (y - exact.y)) / size
    estimate_error = np.linalg.norm(a.T @ (qp.estimate_duals(z) - exact.y)) / size
    assert error < 1e-2
    assert error < 0.1 * estimate_error


def test_non_finite_guess_gets_no_start_and_the_plan_falls_back(iss_rotation):
    qp, z = _first_subproblem(iss_rotation, cold_guess(iss_rotation))
    z[5] = np.nan
    assert qp.equality_start(z) is None
    assert qp.warm_start_from(np.full((qp.layout.N + 1, NX), np.nan), np.zeros((qp.layout.N, 6)), equality_start=True) is False


@pytest.mark.parametrize("name", ["iss_rotation", "granite_rotation"])
def test_first_qp_from_the_start_needs_fewer_admm_iterations_and_the_plan_the_same_solution(name, request):
    problem = request.getfixturevalue(name)
    guess = cold_guess(problem)
    firsts = []
    for equality_start in (False, True):
        qp, _ = _first_subproblem(problem, guess)
        used = qp.warm_start_from(guess.x, guess.u, equality_start=equality_start)
        assert used is equality_start
        firsts.append(qp.solve().iterations)
    assert firsts[1] < firsts[0]
    assert firsts[1] <= 2 * OSQP_CHECK_INTERVAL  # it starts at the QP's solution: done at its first checks
    base = plan(problem, GustoConfig(equality_start=False))
    eqs = plan(problem)  # on by default at this N
    assert base.status is PlanStatus.SOLVED and eqs.status is PlanStatus.SOLVED
    assert eqs.cost == pytest.approx(base.cost, rel=1e-3)
    assert np.max(np.abs(eqs.trajectory.x[:, :3] - base.trajectory.x[:, :3])) < 5e-3


def test_the_plan_records_where_the_first_qp_started_and_every_guess_is_treated_alike(iss_rotation):
    """``equality_start`` applies to the cold and the warm guesses alike; PlanResult.first_qp_start says which start ran."""
    from planner_scp.guesses.geometric import geometric_guess

    warm = geometric_guess(iss_rotation)
    runs = {(eq, kind): plan(iss_rotation, GustoConfig(equality_start=eq), initial_guess=warm if kind == "warm" else "cold")
            for eq in (False, True) for kind in ("cold", "warm")}
    assert {key: r.first_qp_start for key, r in runs.items()} == {
        (False, "cold"): "guess", (False, "warm"): "guess", (True, "cold"): "equality", (True, "warm"): "equality"}
    assert all(r.status is PlanStatus.SOLVED for r in runs.values())
    assert runs[(True, "warm")].history[0].qp_iterations < runs[(False, "warm")].history[0].qp_iterations
    assert runs[(True, "warm")].to_dict()["first_qp_start"] == "equality"
    flight = plan(iss_rotation, GustoConfig(equality_start=True, dual_warm_start=False, dual_restart=False), initial_guess=warm)
    assert flight.first_qp_start == "guess"  # the Newton point's multipliers are a dual warm start: off with it


def test_the_start_is_the_default_up_to_its_knot_limit_and_estimated_multipliers_beyond(iss_rotation):
    """Default on where N <= equality_start_max_knots (200); above it the first QP starts from the guess."""
    assert iss_rotation.num_knots <= GustoConfig().equality_start_max_knots
    assert plan(iss_rotation).first_qp_start == "equality"
    limited = GustoConfig(equality_start_max_knots=iss_rotation.num_knots - 1)
    below = plan(iss_rotation, limited)
    assert below.first_qp_start == "guess" and below.status is PlanStatus.SOLVED
    assert plan(iss_rotation, GustoConfig(equality_start_max_knots=iss_rotation.num_knots)).first_qp_start == "equality"


@pytest.mark.parametrize("name", ["iss_obstacle", "granite_rotation"])
def test_held_row_sets_from_one_factorisation_solve_what_a_fresh_factorisation_solves(name, request):
    """HeldRowKKT: a later row set (some rows dropped, others added) solved through the border of the
    first set's factorisation gives the solution of that set's own KKT system."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from planner_scp.scp.qp.equality_start import EQUALITY_START_PROXIMAL, EQUALITY_START_REGULARISATION
    from planner_scp.scp.qp.kkt import HeldRowKKT, kkt_matrix

    problem = request.getfixturevalue(name)
    qp, z = _first_subproblem(problem, cold_guess(problem))
    a = sp.csr_matrix(qp.matrix())
    hessian = qp.values.P.diagonal() + EQUALITY_START_PROXIMAL
    fixed = np.flatnonzero((qp.values.u - qp.values.l) <= 1e-12 * (1.0 + np.abs(qp.values.l)))
    goal = qp.layout.row_blocks["bounds"].start + NX * qp.layout.N + np.arange(3)
    ball = np.arange(qp.layout.row_blocks["goal_ball"].start, qp.layout.row_blocks["goal_ball"].stop)
    slack = np.arange(qp.layout.slack_rows.start, qp.layout.slack_rows.stop)
    first = np.union1d(np.union1d(fixed, goal), slack)
    later = np.union1d(np.setdiff1d(first, np.r_[goal, slack[:4]]), ball[[0, 5, 11]])  # 7 dropped, 3 added
    rng = np.random.default_rng(0)
    target = rng.normal(size=a.shape[0]) * 0.1
    target[fixed] = qp.values.l[fixed]
    r_primal = EQUALITY_START_PROXIMAL * z - qp.values.q
    system = HeldRowKKT(hessian, a, EQUALITY_START_REGULARISATION)
    for rows in (first, later):
        x, y = system.solve(rows, r_primal, target[rows])
        direct = spla.spsolve(kkt_matrix(hessian, a[rows], EQUALITY_START_REGULARISATION),
                              np.concatenate([r_primal, target[rows]]))
        assert np.max(np.abs(x - direct[:qp.layout.nz])) <= 1e-9 * max(1.0, np.max(np.abs(direct[:qp.layout.nz])))
        assert np.max(np.abs(y - direct[qp.layout.nz:])) <= 1e-9 * max(1.0, np.max(np.abs(direct[qp.layout.nz:])))
    assert system.base is first  # the later set reused the first set's factorisation


@pytest.mark.parametrize("name", ["iss_rotation", "granite_rotation"])
def test_the_goal_vertex_is_the_linear_programmes_optimum(name, request):
    """The precomputed vertices of the goal polytope give the vertex linprog finds; where a bound cuts the
    polytope (a goal by the keep-in wall) the linear programme itself runs."""
    from scipy.optimize import linprog

    problem = request.getfixturevalue(name)
    qp, _ = _first_subproblem(problem, cold_guess(problem))
    goal = qp.layout.row_blocks["bounds"].start + NX * qp.layout.N + np.arange(3)
    lower, upper = qp.values.l[goal], qp.values.u[goal]
    bound = qp.values.u[qp.layout.row_blocks["goal_ball"]]
    box = list(zip(np.maximum(lower, -1e9), np.minimum(upper, 1e9), strict=True))
    rng = np.random.default_rng(1)
    for pull in rng.normal(size=(200, 3)):
        lp = linprog(-pull, A_ub=BALL_DIRECTIONS, b_ub=bound, bounds=box, method="highs")
        expected = BALL_DIRECTIONS @ lp.x >= bound - 1e-9 * (1.0 + np.abs(bound))
        assert np.array_equal(goal_vertex(qp.layout, qp.values, pull, lower, upper), expected)
    assert goal_polytope_vertex(qp.values, np.ones(3), np.maximum(lower, -1e9), np.minimum(upper, 1e9)) is not None
    cut = upper.copy()
    cut[0] = qp.values.goal_center[0] + 0.5 * qp.values.goal_radius  # a wall through the polytope
    assert goal_polytope_vertex(qp.values, np.ones(3), np.maximum(lower, -1e9), np.minimum(cut, 1e9)) is None
    tight = goal_vertex(qp.layout, qp.values, np.array([1.0, 0.2, 0.1]), lower, cut)
    lp = linprog(-np.array([1.0, 0.2, 0.1]), A_ub=BALL_DIRECTIONS, b_ub=bound,
                 bounds=list(zip(np.maximum(lower, -1e9), np.minimum(cut, 1e9), strict=True)), method="highs")
    assert np.array_equal(tight, BALL_DIRECTIONS @ lp.x >= bound - 1e-9 * (1.0 + np.abs(bound)))
