"""GuSTO: Algorithm 1's accept/reject logic and Delta/omega updates, and end-to-end solves."""

import itertools
import time
from dataclasses import replace

import numpy as np
import pytest
from conftest import make_problem
from independent_check import assert_feasible

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.core.quaternion import yaw_quaternion
from planner_scp.core.result import PlanStatus
from planner_scp.guesses.geometric import timed_trajectory
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan


def _run(problem, **cfg):
    history = []
    res = plan(problem, GustoConfig().with_overrides(cfg), callback=history.append)
    return res, history


def test_translation_is_accepted_with_zero_model_error(iss_translation):
    res, hist = _run(iss_translation)
    assert res.status is PlanStatus.SOLVED
    assert all(h.accepted for h in hist)
    assert hist[0].rho < 1e-8  # the translational dynamics are linear: the model is exact
    assert hist[0].trust_region == 100.0 and hist[-1].trust_region == 100.0  # min(beta_succ Delta, Delta_0)


def test_accuracy_rejection_shrinks_trust_region(iss_rotation):
    # a tiny rho_1 rejects every rotational step on model accuracy: Delta <- beta_fail Delta, omega kept
    res, hist = _run(iss_rotation, rho_0=1e-12, rho_1=1e-11, max_iterations=3, beta_fail=0.5)
    assert [h.reason for h in hist] == ["accuracy"] * 3
    assert [h.trust_region for h in hist] == [100.0, 50.0, 25.0]
    assert len({h.penalty for h in hist}) == 1
    assert res.status is PlanStatus.MAX_ITERATIONS and "no subproblem solution was accepted" in res.message


@pytest.mark.parametrize("name", ["iss_translation", "iss_rotation", "iss_obstacle"])
def test_a_plan_stops_where_the_next_subproblem_would_return_its_iterate(name, request):
    """The fixed-point test only drops the iteration that would confirm the plan: the same trajectory,
    one SCP iteration fewer at most; a convex move (translation, no keep-out) converges in one."""
    problem = request.getfixturevalue(name)
    res, hist = _run(problem)
    full, _ = _run(problem, stop_at_fixed_point=False)
    assert res.solved and full.solved, (res.message, full.message)
    assert full.scp_iterations - 1 <= res.scp_iterations <= full.scp_iterations
    assert res.scp_iterations == len(hist) and res.qp_iterations == sum(h.qp_iterations for h in hist)
    assert res.cost == pytest.approx(full.cost, rel=1e-4)
    assert np.max(np.abs(res.trajectory.x[:, :3] - full.trajectory.x[:, :3])) < 1e-3
    assert_feasible(problem, res.trajectory)
    if name == "iss_translation":
        assert (res.scp_iterations, full.scp_iterations) == (1, 2)


def test_trust_region_rejection_raises_penalty_and_fails_past_omega_max(iss_rotation):
    res, hist = _run(iss_rotation, trust_region_init=1e-4, penalty_init=1.0, gamma_fail=10.0, penalty_max=1e3)
    assert hist[0].reason == "trust_region" and hist[0].step > 1e-4
    penalties = [h.penalty for h in hist]
    assert penalties == [1.0, 10.0, 100.0, 1000.0][: len(penalties)]
    assert res.status is PlanStatus.FAILED and "omega_max" in res.message


def test_penalty_grows_while_keepout_is_violated_and_fails_past_omega_max(iss):
    # a wall across the whole module: no feasible path, so every accepted step violates the keep-out
    pb = make_problem(iss, [10.9, -8.0, 4.85], [10.9, -6.0, 4.85],
                      obstacles=[([10.0, -7.1, 4.1], [12.2, -6.9, 5.9])], num_knots=20)
    res, hist = _run(pb, penalty_init=1.0, penalty_max=1e4, stall_restart="")  # Algorithm 1 alone
    accepted = [h for h in hist if h.accepted]
    assert all(h.constraint_violation > 5e-3 for h in accepted)
    assert [h.penalty for h in accepted] == [5.0 ** k for k in range(len(accepted))]
    assert res.status is PlanStatus.FAILED and "omega_max" in res.message and not res.restart
    # with the stall restart (the default): one restart from the geometric path, and still a failure
    res, hist = _run(pb, penalty_init=1.0, penalty_max=1e4)
    assert res.restart.startswith("geometric after SCP iteration ")
    assert res.status is PlanStatus.FAILED and "omega_max" in res.message
    assert res.scp_iterations == len(hist)


def _under_the_notch(iss, num_knots: int = 60):
    """The mission's T18 leg (HOME -> beyond a 0.7 m box) with the JEM's zone keep-outs around it: the
    box's top faces the keep-in union's notch (a keep-out here) across a gap narrower than twice the
    safe distance; the box's sides are open."""
    env = replace(iss, keep_in=Box(np.array([9.94, -9.96, 3.94]), np.array([12.2959, -6.54, 6.16])))
    notches = [([9.9, -10.0, 5.9506], [12.3359, -6.5, 6.2]), ([9.9, -9.2365, 5.918], [12.3359, -6.5, 5.9506]),
               ([11.995, -9.2365, 3.9], [12.3359, -6.5, 5.918]), ([11.8722, -10.5727, 4.4233], [12.3539, -9.633, 5.6942])]
    return make_problem(env, [10.9, -7.5, 4.9], [11.5, -9.0, 5.2], obstacles=[([10.85, -8.65, 4.65], [11.55, -7.95, 5.35])],
                        num_knots=num_knots, horizon_s=39.5, robot_radius=0.26,
                        zone_keepouts=[Box(np.array(lo), np.array(hi)) for lo, hi in notches])


def _over_the_top(problem):
    """A guess over the box's top, into the gap under the notch (as the network's detour did on T18)."""
    top = 5.66
    points = np.array([problem.start.position, [11.2, -7.75, top], [11.2, -8.85, top], problem.goal.position])
    return timed_trajectory(problem, points)


def test_a_plan_stalled_against_a_narrow_gap_restarts_from_the_geometric_path(iss):
    problem = _under_the_notch(iss)
    guess = _over_the_top(problem)
    stuck = []
    alone = plan(problem, GustoConfig().with_overrides({"max_iterations": 15, "stall_restart": ""}),
                 initial_guess=guess, callback=stuck.append)
    # Algorithm 1 alone is held against the keep-out while the penalty weight rises (whether it later
    # slips out of the gap, and when, is up to ADMM's iterates at its cap)
    assert all(h.constraint_violation > 0.02 for h in stuck[:4])
    assert [h.penalty for h in stuck[:4]] == [10.0 * 5.0 ** k for k in range(4)]
    history = []
    res = plan(problem, GustoConfig().with_overrides({"max_iterations": 15}), initial_guess=guess,
               callback=history.append)
    assert res.status is PlanStatus.SOLVED, res.message
    assert res.restart.startswith("geometric after SCP iteration 3 ")  # 2 iterations after the first
    assert res.scp_iterations == len(history) <= 15
    assert res.qp_iterations == sum(h.qp_iterations for h in history)  # both attempts count
    assert res.qp_iterations < alone.qp_iterations or alone.status is not PlanStatus.SOLVED
    assert_feasible(problem, res.trajectory)


def test_the_straight_line_goes_round_the_side_with_room(iss):
    """The cold start crosses the box; the face rule sends it round a side, not over the top into the
    gap under the notch (where it used to stall until the restart): no restart, feasible."""
    problem = _under_the_notch(iss)
    res, hist = _run(problem, max_iterations=15)
    assert res.status is PlanStatus.SOLVED and not res.restart, res.message
    assert all(h.penalty == hist[0].penalty for h in hist)  # never pressed against a keep-out
    assert_feasible(problem, res.trajectory)
    top = problem.obstacles[0].hi[2] + problem.safe_distance
    assert np.all(res.trajectory.x[:, 2] < top)


def test_the_stall_restart_is_a_checked_setting():
    assert GustoConfig().with_overrides({"stall_restart": None}).stall_restart == ""  # an empty YAML value
    with pytest.raises(ProblemError) as exc:
        GustoConfig().with_overrides({"stall_restart": "nn"})
    assert exc.value.field == "stall_restart"
    with pytest.raises(ProblemError) as exc:
        GustoConfig().with_overrides({"stall_iterations": 0})
    assert exc.value.field == "stall_iterations"


def test_penalty_resets_to_omega0_once_feasible(iss_obstacle):
    res, hist = _run(iss_obstacle, penalty_init=1.0)
    assert res.solved
    accepted = [h for h in hist if h.accepted]
    for prev, nxt in itertools.pairwise(accepted):
        expected = prev.penalty * 5.0 if prev.constraint_violation > 5e-3 else 1.0
        assert nxt.penalty == pytest.approx(expected)


def test_subproblem_pattern_is_fixed_and_values_update_in_place(iss_obstacle, monkeypatch):
    """Watched where it matters, at OSQP: one set-up per plan, then every QP of the plan is solved in
    that same workspace after in-place updates whose constraint values (``Ax``) have the set-up's
    sparsity (its nnz) and change as the linearisation moves; never a second set-up."""
    import osqp

    setups, updates, solves = [], [], []
    real_setup, real_update, real_solve = osqp.OSQP.setup, osqp.OSQP.update, osqp.OSQP.solve

    def setup(self, P, q, A, l, u, **settings):
        setups.append((id(self), A.nnz, np.array(A.data, copy=True)))
        return real_setup(self, P, q, A, l, u, **settings)

    def update(self, **values):
        updates.append((id(self), {k: np.array(v, copy=True) for k, v in values.items()}))
        return real_update(self, **values)

    def solve(self, *args, **kwargs):
        solves.append(id(self))
        return real_solve(self, *args, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "setup", setup)
    monkeypatch.setattr(osqp.OSQP, "update", update)
    monkeypatch.setattr(osqp.OSQP, "solve", solve)
    res = plan(iss_obstacle, initial_guess="cold")
    assert res.solved and res.scp_iterations >= 2, res.message
    assert len(setups) == 1, f"{len(setups)} OSQP set-ups in one plan"
    (workspace, nnz, a0), = setups
    assert len(solves) >= 2 and set(solves) == {workspace}  # every QP in the one workspace
    assert updates and {w for w, _ in updates} == {workspace}
    ax = [v["Ax"] for _, v in updates if "Ax" in v]
    assert ax, "no update of the constraint values: the linearisation never reached OSQP"
    assert all(a.shape == (nnz,) for a in ax)  # the same pattern
    assert any(not np.array_equal(a, a0) for a in ax)  # new values in it


@pytest.mark.parametrize("name", ["iss_translation", "iss_rotation", "iss_obstacle"])
def test_iss_solutions_pass_independent_check(name, request):
    problem = request.getfixturevalue(name)
    res = plan(problem)
    assert res.status is PlanStatus.SOLVED, res.message
    assert res.qp_iterations > 0 and res.scp_iterations >= 1
    assert 0 < res.qp_time_s <= res.solve_time_s
    assert res.cost == pytest.approx(float(np.sum(res.trajectory.u ** 2) * problem.dt))
    assert_feasible(problem, res.trajectory)


def test_two_obstacles_are_both_avoided(iss):
    pb = make_problem(iss, [10.9, -8.3, 4.85], [10.9, -5.6, 4.85],
                      obstacles=[([10.7, -7.6, 4.6], [11.1, -7.3, 5.1]), ([10.6, -6.6, 4.5], [11.2, -6.3, 5.2])],
                      num_knots=40)
    res = plan(pb)
    assert res.solved, res.message
    assert_feasible(pb, res.trajectory)


def test_granite_rotation_stays_planar(granite):
    pb = make_problem(granite, [-0.4, 0.4, -0.675], [0.4, -0.3, -0.675], q1=yaw_quaternion(np.pi * 0.9), num_knots=30)
    res = plan(pb)
    assert res.solved, res.message
    x = res.trajectory.x
    assert np.allclose(x[:, 2], -0.675) and np.allclose(x[:, [5, 6, 7, 10, 11]], 0.0, atol=1e-9)
    assert np.allclose(res.trajectory.u[:, [2, 3, 4]], 0.0, atol=1e-9)
    assert_feasible(pb, res.trajectory)


def test_granite_obstacle(granite):
    pb = make_problem(granite, [0.64, -0.3, -0.675], [-0.2, 0.3, -0.675],
                      obstacles=[([0.14, -0.21, -2.0], [0.24, 0.09, 0.0])], num_knots=30)
    res = plan(pb)
    assert res.solved, res.message
    assert_feasible(pb, res.trajectory)


def test_too_short_horizon_is_reported_infeasible(iss):
    pb = make_problem(iss, [10.9, -8.0, 4.8], [11.2, -6.0, 5.0], horizon_s=5.0, num_knots=20)
    res = plan(pb)
    assert res.status is PlanStatus.INFEASIBLE
    assert "horizon" in res.message


def test_bad_guess_and_config_are_invalid_input_not_exceptions(iss_translation):
    res = plan(iss_translation, initial_guess="telepathy")
    assert res.status is PlanStatus.INVALID_INPUT and "initial_guess" in res.message
    with pytest.raises(ProblemError, match="penalty_max"):
        GustoConfig(penalty_max=0.5)


def test_cancel_stops_between_iterations(iss_rotation):
    calls = []
    res = plan(iss_rotation, should_stop=lambda: len(calls) >= 1, callback=calls.append)
    assert res.status is PlanStatus.CANCELLED and res.scp_iterations == 1


def test_time_limit_stops_between_iterations(iss_rotation):
    """time_limit_s is checked before each SCP iteration: a first iteration made to outlast the limit
    (its callback sleeps 0.2 s against 0.05 s) is the only one, whatever the machine's speed."""
    calls = []

    def slow(rec):
        calls.append(rec)
        time.sleep(0.2)

    res = plan(iss_rotation, GustoConfig(time_limit_s=0.05), initial_guess="cold", callback=slow)
    assert res.status is PlanStatus.MAX_ITERATIONS and "time limit 0.05 s reached after 1 SCP iterations" in res.message
    assert res.scp_iterations == 1 and len(calls) == 1
    unlimited = plan(iss_rotation, GustoConfig(), initial_guess="cold")
    assert unlimited.solved and unlimited.scp_iterations > 1  # the limit, not convergence, stopped it


def test_stored_solution_regression():
    """A fixed problem (a box across the straight line, a quarter turn) against an independent optimum:
    the CasADi + IPOPT peer's solution of the same discretisation stored in test/data/ipopt_reference.json
    (written by bench/ipopt_reference.py, not by GuSTO). GuSTO's plan must pass the independent
    check, go round the box the same way and cost within 1 % of that optimum (a converged plan of this
    solver, whatever its iteration counts; 0.07 % when the file was written). Below the optimum by more
    than the tolerances allow would mean constraints were not met."""
    import json
    from pathlib import Path

    from planner_scp.files.problem_file import problem_from_dict

    ref = json.loads((Path(__file__).resolve().parents[1] / "data" / "ipopt_reference.json").read_text())
    pb = problem_from_dict(ref["problem"])
    res = plan(pb)
    assert res.solved, res.message
    assert_feasible(pb, res.trajectory)
    optimum = ref["cost"]
    assert optimum * (1 - 2e-3) <= res.cost <= optimum * 1.01, (res.cost, optimum)
    # the same local optimum: the path within a few centimetres of IPOPT's at every knot
    gap = np.linalg.norm(res.trajectory.x[:, :3] - np.asarray(ref["positions"]), axis=1)
    assert float(np.max(gap)) < 0.05, float(np.max(gap))
    mid = res.trajectory.x[25, :3]
    assert np.linalg.norm(mid[[0, 2]] - np.array([10.9, 4.85])) > 0.3  # it went around the box


def test_a_plan_runs_with_one_blas_thread_and_restores_the_setting(iss_translation):
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas() -> set[int]:
        return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    with threadpool_limits(limits=2, user_api="blas"):
        seen: list[set[int]] = []
        assert plan(iss_translation, callback=lambda rec: seen.append(blas())).solved
        assert seen and all(s == {1} for s in seen)
        assert blas() == {2}  # restored after the plan
        seen.clear()
        plan(iss_translation, GustoConfig(blas_threads=0), callback=lambda rec: seen.append(blas()))
        assert seen and all(s == {2} for s in seen)  # 0: left as it is
