"""The guess path: every guess but the cold one agrees with the dynamics and ends in the goal set, and a
trajectory on another grid (a solution file) is resampled onto the problem's (guesses.consistency,
guesses.resample, files.solution.load_trajectory)."""

from dataclasses import replace

import numpy as np
import pytest

from planner_scp.core.dynamics import Q
from planner_scp.core.errors import ProblemError
from planner_scp.core.quaternion import angle_between
from planner_scp.core.trajectory import Trajectory
from planner_scp.files.solution import load_trajectory
from planner_scp.guesses.cold import cold_guess
from planner_scp.guesses.consistency import dynamics_defect, goal_position, make_consistent
from planner_scp.guesses.resample import resample
from planner_scp.guesses.resolve import resolve_guess
from planner_scp.scp.gusto import plan


def _ends_in_the_goal_set_at_rest(problem, traj):
    assert np.linalg.norm(traj.x[-1, 0:3] - problem.goal.position) <= problem.goal_position_tolerance
    assert float(angle_between(traj.x[-1, Q], problem.goal.orientation)) <= problem.goal_attitude_tolerance
    assert np.allclose(traj.x[-1, 3:6], 0.0, atol=1e-9) and np.allclose(traj.x[-1, 10:13], 0.0, atol=1e-9)
    assert np.allclose(traj.x[0], problem.start.as_vector())


@pytest.mark.parametrize("name", ["iss_rotation", "iss_obstacle"])
def test_a_perturbed_solution_is_made_to_agree_with_the_dynamics_near_where_it_was(name, request):
    problem = request.getfixturevalue(name)
    solved = plan(problem).trajectory
    rng = np.random.default_rng(1)
    noisy = Trajectory(t=solved.t, x=solved.x + rng.normal(scale=0.01, size=solved.x.shape),
                       u=solved.u * (1 + rng.normal(scale=0.1, size=solved.u.shape)))
    fixed = make_consistent(problem, noisy)
    assert dynamics_defect(problem, noisy) > 1e-3 and dynamics_defect(problem, fixed) <= 1e-9
    _ends_in_the_goal_set_at_rest(problem, fixed)
    assert np.max(np.abs(fixed.x[:, 0:3] - solved.x[:, 0:3])) <= 0.05  # near the path it was given


def test_a_move_at_one_attitude_holds_it_whatever_rotation_the_guess_predicts(iss_translation, iss_rotation):
    solved = plan(iss_translation).trajectory
    rng = np.random.default_rng(2)
    wiggle = solved.x.copy()
    wiggle[1:-1, Q] += rng.normal(scale=0.02, size=wiggle[1:-1, Q].shape)  # a network's small predicted rotation
    wiggle[1:-1, 10:13] += rng.normal(scale=0.01, size=wiggle[1:-1, 10:13].shape)
    guess = Trajectory(t=solved.t, x=wiggle, u=solved.u + np.r_[0, 0, 0, 1e-3, 1e-3, 1e-3])
    fixed = make_consistent(iss_translation, guess)
    assert np.allclose(fixed.x[:, Q], iss_translation.start.orientation, atol=1e-12)
    assert np.allclose(fixed.x[:, 10:13], 0.0, atol=1e-12) and np.allclose(fixed.u[:, 3:6], 0.0, atol=1e-12)
    res = plan(iss_translation, initial_guess=guess)
    assert res.solved and res.scp_iterations == 1, res.message  # the fixed point at once
    # a move that rotates keeps the guess's rotation
    rot = plan(iss_rotation).trajectory
    assert np.max(np.abs(make_consistent(iss_rotation, rot).x[:, Q] - rot.x[:, Q])) < 1e-6


def test_a_consistent_guess_comes_back_unchanged(iss_rotation):
    """A converged plan obeys the dynamics to the solver's tolerance: the guess path leaves it where it is."""
    solved = plan(iss_rotation).trajectory
    again = make_consistent(iss_rotation, solved)
    assert np.max(np.abs(again.x - solved.x)) <= 1e-4
    assert np.max(np.abs(again.u - solved.u)) <= 1e-3 * np.max(np.abs(solved.u))


def test_an_end_outside_the_goal_set_is_moved_onto_it(iss_translation):
    goal = iss_translation.goal.position
    far = goal + np.array([0.05, 0.0, 0.0])
    onto = goal_position(iss_translation, far)
    assert 0 < np.linalg.norm(onto - goal) <= iss_translation.goal_position_tolerance
    inside = goal + np.array([0.001, 0.0, 0.0])
    assert np.array_equal(goal_position(iss_translation, inside), inside)


def test_every_guess_but_the_cold_one_takes_the_guess_path(iss_obstacle):
    cold, kind = resolve_guess("cold", iss_obstacle)
    assert kind == "cold" and np.array_equal(cold.x, cold_guess(iss_obstacle).x)  # the flight's straight line
    geometric, _ = resolve_guess("geometric", iss_obstacle)
    assert dynamics_defect(iss_obstacle, geometric) <= 1e-9
    _ends_in_the_goal_set_at_rest(iss_obstacle, geometric)


def test_a_planar_guess_stays_in_the_plane(granite):
    from planner_scp.core.problem import PlanProblem, State
    from planner_scp.core.quaternion import yaw_quaternion

    problem = PlanProblem.create(granite, State(np.array([-0.4, 0.3, -0.675]), yaw_quaternion(0.0)),
                                 State(np.array([0.3, -0.2, -0.675]), yaw_quaternion(2.0)), num_knots=30)
    solved = plan(problem).trajectory
    guess, _ = resolve_guess(Trajectory(t=solved.t, x=solved.x * 1.001, u=solved.u), problem)
    assert np.allclose(guess.x[:, 2], -0.675) and np.allclose(guess.x[:, [5, 6, 7, 10, 11]], 0.0, atol=1e-12)
    assert np.allclose(guess.u[:, [2, 3, 4]], 0.0)
    assert dynamics_defect(problem, guess) <= 1e-9


def test_a_solution_on_another_grid_is_resampled_and_starts_the_plan_near_its_end(iss_obstacle, tmp_path):
    """A solution at N = 30 replayed at N = 90 (and at a longer horizon) converges in a few SCP iterations,
    fewer QP iterations than the cold start's, at the cold start's cost."""
    coarse = plan(iss_obstacle)
    coarse.save(tmp_path / "coarse.json")
    loaded = load_trajectory(tmp_path / "coarse.json")
    fine = replace(iss_obstacle, num_knots=90)
    on_grid = resample(loaded, fine)
    assert on_grid.num_knots == 90 and np.allclose(on_grid.t, fine.times)
    assert np.allclose(on_grid.x[::3, 0:3], loaded.x[:, 0:3], atol=1e-9)  # the shared knots are the same
    warm, cold = plan(fine, initial_guess=loaded), plan(fine)
    assert warm.solved and warm.scp_iterations <= 3 and warm.qp_iterations < cold.qp_iterations
    assert abs(warm.cost - cold.cost) <= 0.01 * cold.cost
    slower = replace(iss_obstacle, horizon_s=iss_obstacle.horizon_s * 1.5)
    stretched = resample(loaded, slower)
    assert np.allclose(stretched.x[:, 3:6], loaded.x[:, 3:6] / 1.5)  # the same path, slower
    assert plan(slower, initial_guess=loaded).solved


_KNOT = "[0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0]"
_NAN_KNOT = "[NaN, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0]"


@pytest.mark.parametrize("content, reason", [
    ("not json", "not a JSON solution file"),
    ('{"t": [0, 1], "x": [[1]], "u": []}', "needs t [N+1]"),
    (f'{{"t": [0, 1], "x": [{_NAN_KNOT}, {_KNOT}], "u": [[0, 0, 0, 0, 0, 0]]}}', "NaN"),
    (f'{{"t": [1, 0], "x": [{_KNOT}, {_KNOT}], "u": [[0, 0, 0, 0, 0, 0]]}}', "start at 0 and increase"),
])
def test_a_malformed_solution_file_is_an_error_naming_it(tmp_path, content, reason):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ProblemError, match="initial_guess") as info:
        load_trajectory(path)
    assert reason in str(info.value)
