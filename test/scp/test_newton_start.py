"""The Newton start (scp.qp.newton_start) and the choice among starts (scp.qp.residual, ConvexSubproblem)."""

from pathlib import Path

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from conftest import make_problem

from planner_scp.files.problem_file import load_problem
from planner_scp.guesses.cold import cold_guess
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan
from planner_scp.scp.linearization import linearize
from planner_scp.scp.qp.newton_start import (
    NEWTON_STEPS,
    PROGRESS_STEPS,
    PROXIMAL,
    REGULARISATION,
    DualActiveSet,
    newton_start,
)
from planner_scp.scp.qp.subproblem import ConvexSubproblem
from planner_scp.scp.qp.workspace import CONFIRM_ITERATIONS, OsqpWorkspace

ROOT = Path(__file__).resolve().parents[2]
OSQP_CHECK_INTERVAL = 25  # OSQP's default check_termination: its first look at the residuals
CONFIRMED = 1  # a start the subproblem knows OSQP accepts is confirmed after one (checked) ADMM iteration


@pytest.fixture
def granite_rotation():
    """Planar: the plane's fixed coordinates are bound rows next to the dynamics that keep them."""
    return load_problem(ROOT / "config" / "problems" / "granite_rotation.yaml")


def _subproblem(problem, guess, cfg=None):
    cfg = cfg or GustoConfig()
    qp = ConvexSubproblem(problem, linearize(problem, guess.x, guess.u), cfg.trust_region_init, cfg.penalty_init,
                          cfg.osqp_settings())
    return qp, qp.variables_from(guess.x, guess.u)


def _accurate(qp):
    """The QP solved by OSQP to 1e-10 (the reference the Newton start is held against)."""
    v = qp.values
    s = osqp.OSQP()
    s.setup(v.P, v.q, qp.matrix(), v.l, v.u, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polishing=True,
            verbose=False)
    res = s.solve(raise_error=False)
    assert res.info.status == "solved"
    return res.x, res.y


def _admm_iterations_from(qp, z, y):
    v = qp.values
    s = osqp.OSQP()
    s.setup(v.P, v.q, qp.matrix(), v.l, v.u, **GustoConfig().osqp_settings())
    s.warm_start(x=z, y=y)
    return s.solve(raise_error=False).info.iter


@pytest.mark.parametrize("name", ["iss_translation", "iss_rotation", "iss_obstacle", "granite_rotation"])
def test_from_the_cold_guess_the_newton_start_is_the_first_qps_solution(name, request):
    """Dual active-set steps from the straight line reach the QP's KKT point: OSQP started there stops at
    its first termination check, and the point is the accurate solution (up to the proximal term)."""
    problem = request.getfixturevalue(name)
    qp, z = _subproblem(problem, cold_guess(problem))
    start = qp.newton_start(z)
    assert start is not None and start.converged and start.residual <= 1.0
    z_ref, _ = _accurate(qp)
    assert np.max(np.abs(start.z - z_ref)) <= 1e-3  # OSQP at its default tolerance is no closer
    assert _admm_iterations_from(qp, start.z, start.y) == OSQP_CHECK_INTERVAL
    cold = qp.estimate_duals(z)
    assert _admm_iterations_from(qp, z, cold) > OSQP_CHECK_INTERVAL  # the guess itself is no such point


def test_at_the_flight_grid_a_cold_line_through_a_box_reaches_the_first_qps_solution(iss):
    """At N = 850 the straight line crosses a box over a run of knots: each dual step fixes one knot and
    uncovers the next, so the largest violation saws up and down while it falls from window to window
    (``PROGRESS_STEPS``); a test of single steps gave up after 17 and left OSQP at its cap."""
    problem = make_problem(iss, [10.9, -8.2, 4.85], [10.9, -5.9, 4.85],
                           obstacles=[([10.7, -7.25, 4.65], [11.1, -6.85, 5.05])], num_knots=850)
    qp, z = _subproblem(problem, cold_guess(problem))
    start = qp.newton_start(z)
    assert start is not None and start.converged and start.residual <= 1.0
    assert start.steps > PROGRESS_STEPS
    assert _admm_iterations_from(qp, start.z, start.y) == OSQP_CHECK_INTERVAL


def test_a_cold_line_through_two_boxes_is_given_up_before_the_step_limit(iss):
    """At N = 1260 the straight line crosses two boxes: the dual steps fix the knots inside them one by
    one and the violation falls only slowly (not within NEWTON_STEPS); the progress test gives the start
    up early, and the point it reached is still a candidate."""
    problem = make_problem(iss, [10.8, -9.0, 4.8], [11.0, -5.0, 4.9], q1=[0, 0, 0.3826834, 0.9238795],
                           obstacles=[([10.7, -8.0, 4.6], [11.1, -7.6, 5.0]), ([10.75, -6.5, 4.7], [11.2, -6.1, 5.1])],
                           num_knots=1260)
    qp, z = _subproblem(problem, cold_guess(problem))
    start = qp.newton_start(z)
    assert start is not None and not start.converged
    assert 2 * PROGRESS_STEPS <= start.steps < NEWTON_STEPS
    assert np.all(np.isfinite(start.z)) and np.isfinite(start.residual)


@pytest.mark.parametrize("name", ["iss_rotation", "iss_obstacle"])
def test_at_the_solution_with_its_multipliers_the_newton_start_stays_there(name, request):
    problem = request.getfixturevalue(name)
    qp, _ = _subproblem(problem, cold_guess(problem))
    z_ref, y_ref = _accurate(qp)
    start = qp.newton_start(z_ref, y_ref)
    assert start.converged and start.steps <= 2
    assert np.max(np.abs(start.z - z_ref)) <= 1e-5
    assert start.residual <= 1.0


def test_a_restart_after_an_accepted_step_is_the_new_qps_solution(iss_obstacle):
    """The QP relinearised about the last solution, from that solution and its multipliers."""
    qp, _ = _subproblem(iss_obstacle, cold_guess(iss_obstacle))
    qp.warm_start_from(cold_guess(iss_obstacle).x, cold_guess(iss_obstacle).u, equality_start=True)
    sol = qp.solve()
    cfg = GustoConfig()
    z_last, y_last = qp._last_z, qp._last_y
    kind = qp.update(linearize(iss_obstacle, sol.x, sol.u), cfg.trust_region_init, cfg.penalty_init,
                     estimate_duals=True, newton=True)
    assert kind == "newton"
    start = newton_start(qp.layout, qp.values, z_last, qp.tolerance, y_last)
    assert start.converged
    again = qp.solve()
    assert again.iterations == CONFIRMED
    # the confirmed Newton start is the QP's solution, objective and all
    assert np.allclose(qp.variables_from(again.x, again.u)[: qp.layout.off_tr], start.z[: qp.layout.off_tr],
                       rtol=0, atol=1e-9)
    assert again.objective == pytest.approx(0.5 * start.z @ (qp.values.P @ start.z) + qp.values.q @ start.z,
                                            rel=1e-12)


def test_a_non_finite_point_gets_no_newton_start_and_the_guess_starts(iss_rotation):
    qp, z = _subproblem(iss_rotation, cold_guess(iss_rotation))
    assert qp.newton_start(np.full_like(z, np.nan)) is None
    n = qp.layout.N
    assert qp.warm_start_from(np.full((n + 1, 13), np.nan), np.zeros((n, 6)), equality_start=True) == "guess"


def test_the_start_nearest_the_kkt_conditions_is_taken(iss_rotation):
    """From the cold guess the Newton point wins; from the converged solution (a guess that is already a
    KKT point of its own linearisation) the first QP starts at a point OSQP accepts at once (the
    solution or its Newton point, the QP's solution) and the plan stops after one QP."""
    qp, _ = _subproblem(iss_rotation, cold_guess(iss_rotation))
    cold = cold_guess(iss_rotation)
    assert qp.warm_start_from(cold.x, cold.u, equality_start=True) == "equality"
    solved = plan(iss_rotation)
    again = plan(iss_rotation, initial_guess=solved.trajectory)
    assert again.solved and again.scp_iterations == 1 and again.qp_iterations == CONFIRMED
    assert abs(again.cost - solved.cost) <= 1e-3 * solved.cost


class _CountingEstimates(ConvexSubproblem):
    """The subproblem, counting its multiplier estimates."""

    estimates = 0

    def estimate_duals(self, z):
        self.estimates += 1
        return super().estimate_duals(z)


def test_a_newton_point_osqp_accepts_spares_the_other_candidates(iss_obstacle):
    """Where the Newton point is one OSQP accepts at once (ADMM stops at its first check from it), the
    multipliers are not estimated, at the first QP or a restart."""
    cfg, guess = GustoConfig(), cold_guess(iss_obstacle)
    qp = _CountingEstimates(iss_obstacle, linearize(iss_obstacle, guess.x, guess.u), cfg.trust_region_init,
                            cfg.penalty_init, cfg.osqp_settings())
    assert qp.warm_start_from(guess.x, guess.u, equality_start=True) == "equality"
    sol = qp.solve()
    assert sol.iterations == CONFIRMED
    assert qp.update(linearize(iss_obstacle, sol.x, sol.u), cfg.trust_region_init, cfg.penalty_init,
                     estimate_duals=True, newton=True) == "newton"
    assert qp.estimates == 0
    qp.warm_start_from(guess.x, guess.u, equality_start=False)  # no Newton point: the guess's are estimated
    assert qp.estimates == 1


def test_equality_start_max_knots_limits_the_first_qps_newton_start(iss_rotation):
    assert plan(iss_rotation).first_qp_start == "equality"
    limited = GustoConfig(equality_start_max_knots=iss_rotation.num_knots - 1)
    assert plan(iss_rotation, limited).first_qp_start == "guess"


@pytest.mark.parametrize("name", ["iss_obstacle", "granite_rotation"])
def test_bordered_kkt_solves_solve_the_unregularised_system(name, request):
    """HeldRowKKT: a later row set (rows dropped, others added) solved through the border of the first
    set's factorisation, refined, satisfies the unregularised KKT system of that set."""
    from planner_scp.core.kkt import kkt_matrix
    from planner_scp.scp.qp.kkt import HeldRowKKT

    problem = request.getfixturevalue(name)
    qp, z = _subproblem(problem, cold_guess(problem))
    a = sp.csr_matrix(qp.matrix())
    hessian = qp.values.P.diagonal() + PROXIMAL
    fixed = np.flatnonzero((qp.values.u - qp.values.l) <= 1e-12 * (1.0 + np.abs(qp.values.l)))
    goal = qp.layout.goal_rows
    ball = np.arange(qp.layout.row_blocks["goal_ball"].start, qp.layout.row_blocks["goal_ball"].stop)
    slack = np.arange(qp.layout.slack_rows.start, qp.layout.slack_rows.stop)
    first = np.union1d(np.union1d(fixed, goal), slack)
    later = np.union1d(np.setdiff1d(first, np.r_[goal, slack[:4]]), ball[[0, 5, 11]])  # 7 dropped, 3 added
    rng = np.random.default_rng(0)
    target = a @ (z + 0.01 * rng.normal(size=z.size))  # consistent for dependent rows (a planar robot's)
    r_primal = PROXIMAL * z - qp.values.q
    system = HeldRowKKT(hessian, a, REGULARISATION)
    for rows in (first, later):
        x, y = system.solve(rows, r_primal, target[rows])
        k0 = kkt_matrix(hessian, a[rows], 0.0)
        rhs = np.concatenate([r_primal, target[rows]])
        assert np.max(np.abs(k0 @ np.concatenate([x, y]) - rhs)) <= 1e-8 * max(1.0, np.max(np.abs(rhs)))
    assert system.base is first  # the later set reused the first set's factorisation


def test_a_step_direction_from_a_rows_border_column_is_the_direction_solved(iss_obstacle):
    """HeldRowKKT.solve with ``row_multiple=(p, c)`` (the right-hand side c times row p of A, targets zero)
    takes its base solve from p's cached border column: the same direction as the plain solve, for a row
    outside the factorised set and for one in it but dropped now, either sign."""
    from planner_scp.scp.qp.kkt import HeldRowKKT

    qp, _ = _subproblem(iss_obstacle, cold_guess(iss_obstacle))
    a = sp.csr_matrix(qp.matrix())
    hessian = qp.values.P.diagonal() + PROXIMAL
    fixed = np.flatnonzero((qp.values.u - qp.values.l) <= 1e-12 * (1.0 + np.abs(qp.values.l)))
    ball = np.arange(qp.layout.row_blocks["goal_ball"].start, qp.layout.row_blocks["goal_ball"].stop)
    first = np.union1d(fixed, ball[:3])
    later = np.union1d(fixed, ball[1:3])  # ball[0] is in the factorised set but dropped
    system = HeldRowKKT(hessian, a, REGULARISATION)
    system.solve(first, np.zeros(a.shape[1]), np.zeros(first.size))
    for rows, p in ((first, int(ball[7])), (later, int(ball[0])), (later, int(ball[9]))):
        for c in (1.0, -1.0):
            a_p = a[p].toarray().ravel()
            plain = system.solve(rows, c * a_p, np.zeros(rows.size), refinement=0)
            cached = system.solve(rows, c * a_p, np.zeros(rows.size), refinement=0, row_multiple=(p, c))
            for u, v in zip(plain, cached, strict=True):
                assert np.allclose(u, v, rtol=1e-12, atol=1e-14 * max(1.0, np.max(np.abs(u))))
    assert system.base is first


def test_lazy_trust_region_gives_the_plan_the_trust_region_rows_give(iss_obstacle, iss_rotation):
    """Without the trust-region rows the subproblem is the same wherever its solution stays in the region;
    a plan whose solution leaves it (a small Delta_0) switches to the rows and matches the plan with them."""
    for problem, cfg in ((iss_rotation, {}), (iss_obstacle, {}), (iss_rotation, {"trust_region_init": 0.05})):
        lazy = plan(problem, GustoConfig(lazy_trust_region=True, **cfg))
        rows = plan(problem, GustoConfig(lazy_trust_region=False, **cfg))
        assert lazy.status == rows.status and lazy.scp_iterations == rows.scp_iterations
        assert abs(lazy.cost - rows.cost) <= 1e-6 * max(rows.cost, 1e-9)
        assert [h.reason for h in lazy.history] == [h.reason for h in rows.history]
    small = plan(iss_rotation, GustoConfig(trust_region_init=0.05))
    assert any(h.reason == "trust_region" for h in plan(iss_rotation, GustoConfig(
        trust_region_init=0.05, lazy_trust_region=False)).history) or small.history[0].step <= 0.05 * 1.01


def test_a_restart_reuses_the_last_qps_factorisation_and_finds_the_same_start(iss_obstacle):
    """The next QP's Newton start factorises over a row set the last one kept (numerically only: QDLDL's
    ordering is reused) and reaches the same point as a start that factorises everything afresh."""
    guess = cold_guess(iss_obstacle)
    qp, _ = _subproblem(iss_obstacle, guess)
    qp.warm_start_from(guess.x, guess.u, equality_start=True)
    sol = qp.solve()
    assert qp.kept_factors.reused == 0
    cfg = GustoConfig()
    qp.update(linearize(iss_obstacle, sol.x, sol.u), cfg.trust_region_init, cfg.penalty_init,
              estimate_duals=True, newton=True)
    assert qp.kept_factors.reused >= 1
    z, y = qp._last_z, qp._last_y
    reusing = newton_start(qp.layout, qp.values, z, qp.tolerance, y, kept=qp.kept_factors)
    afresh = newton_start(qp.layout, qp.values, z, qp.tolerance, y)
    assert reusing.converged and afresh.converged and reusing.steps == afresh.steps
    assert np.max(np.abs(reusing.z - afresh.z)) <= 1e-9 and np.max(np.abs(reusing.y - afresh.y)) <= 1e-6


def test_a_confirming_solve_from_a_poor_start_goes_on_to_the_solution_under_the_configured_settings(iss_obstacle):
    """``confirm`` checks every iteration for CONFIRM_ITERATIONS; where the start is no solution ADMM goes
    on from its iterate to the same solution, and the configured settings are back afterwards."""
    qp, _ = _subproblem(iss_obstacle, cold_guess(iss_obstacle))
    v, settings = qp.values, GustoConfig(osqp_max_iter=4000).osqp_settings()
    plain, confirming = (OsqpWorkspace(v.P, v.q, qp.matrix(), v.l, v.u, settings) for _ in range(2))
    res, used = plain.solve()
    res_c, used_c = confirming.solve(confirm=True)
    assert res.info.status == res_c.info.status == "solved"
    assert used > CONFIRM_ITERATIONS and used_c > CONFIRM_ITERATIONS
    assert abs(res_c.info.obj_val - res.info.obj_val) <= 1e-3 * abs(res.info.obj_val)  # (states the cost leaves free
    # may differ: the QP's solution is unique only in the controls)
    st = confirming.solver.settings
    assert (st.check_termination, bool(st.polishing), st.max_iter) == (OSQP_CHECK_INTERVAL, settings["polishing"],
                                                                       settings["max_iter"])
    start = qp.newton_start(qp.variables_from(cold_guess(iss_obstacle).x, cold_guess(iss_obstacle).u))
    assert start.residual <= 1.0
    confirming.warm_start(start.z, start.y)  # from a start OSQP accepts: one checked iteration
    assert confirming.solve(confirm=True)[1] == CONFIRMED


def test_a_row_dependent_on_the_working_set_gets_no_step():
    """Raising the multiplier of a row that the held equalities determine cannot satisfy it: the step is
    refused (unrefined, the regularisation would make it look independent and raise the multipliers
    to ~1e8)."""
    a = sp.csr_matrix(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 2.0, 0.0]]))
    lo, hi = np.array([0.0, 0.0, -1e30]), np.array([0.0, 0.0, -1.0])  # rows 0, 1 equalities; row 2 violated
    das = DualActiveSet(a, np.ones(3), np.zeros(3), lo, hi, np.zeros(3), PROXIMAL, REGULARISATION)
    assert das.resolve()
    assert not das.step(2, 1)
    assert das.side[2] == 0 and np.max(np.abs(das.y)) < 1.0
