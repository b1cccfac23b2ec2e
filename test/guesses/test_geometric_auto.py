"""Geometric initial guess (path around the boxes, timed) and the auto selection among candidates."""

import itertools

import numpy as np
import pytest
from conftest import make_problem

from planner_scp.core.dynamics import discretize
from planner_scp.core.quaternion import from_axis_angle
from planner_scp.guesses.auto import candidates, is_convex, score
from planner_scp.guesses.cold import cold_guess
from planner_scp.guesses.geometric import geometric_guess, segment_is_free, waypoints
from planner_scp.scp.gusto import plan


def test_straight_line_when_free_and_dynamically_consistent(iss_rotation):
    pts = waypoints(iss_rotation)
    assert len(pts) == 2
    g = geometric_guess(iss_rotation)
    psi, _, _ = discretize(g.x[:-1], g.u, iss_rotation.dt, iss_rotation.robot)
    assert np.max(np.abs(psi - g.x[1:])) < 1e-3  # the timed motion is (nearly) a solution of the dynamics
    assert np.allclose(g.x[-1, :3], iss_rotation.goal.position) and np.allclose(g.x[-1, 3:6], 0)
    q_end = g.x[-1, 6:10]
    assert abs(abs(q_end @ iss_rotation.goal.orientation) - 1) < 1e-9


@pytest.mark.parametrize("env_name", ["iss", "granite"])
def test_path_goes_around_obstacles(env_name, request):
    env = request.getfixturevalue(env_name)
    if env_name == "iss":
        pb = make_problem(env, [10.9, -8.3, 4.85], [10.9, -5.6, 4.85],
                          obstacles=[([10.5, -7.6, 4.3], [11.3, -7.3, 5.4]), ([10.6, -6.6, 4.5], [11.2, -6.3, 5.2])],
                          num_knots=40)
    else:
        pb = make_problem(env, [0.64, -0.3, -0.675], [-0.2, 0.3, -0.675],
                          obstacles=[([0.14, -0.21, -2.0], [0.24, 0.09, 0.0])], num_knots=40)
    pts = waypoints(pb)
    assert len(pts) > 2
    assert all(segment_is_free(a, b, pb.obstacles, pb.safe_distance - 1e-3) for a, b in itertools.pairwise(pts))
    g = geometric_guess(pb)
    for box in pb.obstacles:
        assert np.min(box.signed_distance(g.x[:, :3])[0]) >= pb.safe_distance - 1e-6
    if env.planar:
        assert np.allclose(g.x[:, 2], env.plane_z)
    res = plan(pb, initial_guess="geometric")
    assert res.solved and res.initial_guess == "geometric"


def test_auto_scores_and_reports_the_winner(iss_obstacle):
    kinds = [k for k, _ in candidates(iss_obstacle)]
    assert {"cold", "geometric"} <= set(kinds)
    cold = score(iss_obstacle, cold_guess(iss_obstacle), "cold")
    geo = score(iss_obstacle, geometric_guess(iss_obstacle), "geometric")
    assert cold.collision > 0 and geo.collision == 0  # the straight line crosses the box, the path does not
    assert geo.total < cold.total
    res = plan(iss_obstacle, initial_guess="auto")
    assert res.solved and res.initial_guess.startswith("auto:") and res.initial_guess != "auto:cold"


def test_auto_takes_the_cold_guess_on_a_convex_problem(iss_translation, iss_rotation, iss_obstacle):
    # no box and no attitude change: the QP linearised at the straight line is the problem itself
    assert is_convex(iss_translation) and not is_convex(iss_rotation) and not is_convex(iss_obstacle)
    res = plan(iss_translation, initial_guess="auto")
    assert res.solved and res.initial_guess == "auto:cold"
    assert np.allclose(res.initial_trajectory.x, cold_guess(iss_translation).x)
    assert plan(iss_rotation, initial_guess="auto").initial_guess != "auto:cold"


def test_auto_takes_the_cold_guess_when_the_straight_line_clears_the_boxes_and_barely_turns(iss):
    from planner_scp.guesses.auto import NEAR_CONVEX_ROTATION, cold_suffices

    start, goal = [10.9, -8.0, 4.85], [10.9, -6.0, 4.85]
    aside = [([11.3, -7.2, 4.6], [11.6, -6.8, 5.1])]  # 0.4 m off the line: clear by more than the safe distance
    across = [([10.7, -7.2, 4.6], [11.1, -6.8, 5.1])]
    small = from_axis_angle([0, 0, 1], 0.8 * NEAR_CONVEX_ROTATION)
    large = from_axis_angle([0, 0, 1], 1.2 * NEAR_CONVEX_ROTATION)
    clear = make_problem(iss, start, goal, q1=small, obstacles=aside, num_knots=30)
    assert not is_convex(clear) and cold_suffices(clear)
    res = plan(clear, initial_guess="auto")
    assert res.solved and res.initial_guess == "auto:cold"
    assert not cold_suffices(make_problem(iss, start, goal, q1=small, obstacles=across, num_knots=30))
    assert not cold_suffices(make_problem(iss, start, goal, q1=large, obstacles=aside, num_knots=30))
    assert not cold_suffices(make_problem(iss, start, goal, q1=large, num_knots=30))


def test_pushed_path_keeps_the_line_and_leaves_the_box_through_one_face(iss, iss_rotation):
    from planner_scp.guesses.geometric import PUSH_MARGIN, pushed_guess, pushed_waypoints

    assert pushed_waypoints(iss_rotation) is None and pushed_guess(iss_rotation) is None  # a clear line: nothing to push
    # the line x = 10.9 crosses the box off-centre: its +x face (10.95 + margin) needs the least push
    box = ([10.6, -7.2, 4.6], [10.95, -6.8, 5.1])
    pb = make_problem(iss, [10.9, -8.0, 4.85], [10.9, -6.0, 4.85], obstacles=[box], num_knots=40)
    pts = pushed_waypoints(pb)
    assert pts is not None and len(pts) > 2
    assert all(segment_is_free(a, b, pb.obstacles, pb.safe_distance) for a, b in itertools.pairwise(pts))
    plane = 10.95 + pb.safe_distance + PUSH_MARGIN
    assert np.allclose(pts[1:-1, 0], plane) and np.allclose(pts[:, 2], 4.85)  # only x moved, onto that face
    g = pushed_guess(pb)
    for b in pb.obstacles:
        assert np.min(b.signed_distance(g.x[:, :3])[0]) >= pb.safe_distance - 1e-6
    assert "pushed" in [k for k, _ in candidates(pb)]
    assert plan(pb, initial_guess=g).solved


def test_pushed_path_on_the_table_stays_on_the_table(granite):
    from planner_scp.guesses.geometric import pushed_guess

    pb = make_problem(granite, [0.64, -0.3, -0.675], [-0.2, 0.3, -0.675],
                      obstacles=[([0.14, -0.21, -2.0], [0.24, 0.09, 0.0])], num_knots=40)
    g = pushed_guess(pb)
    assert g is not None and np.allclose(g.x[:, 2], granite.plane_z)
    assert np.min(pb.obstacles[0].signed_distance(g.x[:, :3])[0]) >= pb.safe_distance - 1e-6


def test_the_paths_keep_clear_of_the_zone_keep_outs_too(iss):
    """The mission's T18: a 0.7 m box under the keep-in union's notch leaves a gap above it (0.57 m) narrower
    than the safe distance on both sides; the least push goes over the top into that gap. The paths keep
    clear of every keep-out the plan has (obstacles and zone keep-outs), so they go round another side."""
    from planner_scp.core.problem import Box
    from planner_scp.guesses.geometric import pushed_guess, pushed_waypoints

    notch = Box(np.array([9.9, -9.236, 5.918]), np.array([12.336, -6.5, 6.2]))
    pb = make_problem(iss, [10.9, -7.5, 4.9], [11.5, -9.0, 5.2], obstacles=[([10.85, -8.65, 4.65], [11.55, -7.95, 5.35])],
                      num_knots=40, zone_keepouts=[notch])
    assert pb.keep_outs[-1] is notch
    for points in (pushed_waypoints(pb), waypoints(pb)):
        assert points is not None and len(points) > 2
        assert all(segment_is_free(a, b, pb.keep_outs, pb.safe_distance - 1e-3) for a, b in itertools.pairwise(points))
    for guess in (pushed_guess(pb), geometric_guess(pb)):
        for box in pb.keep_outs:
            assert np.min(box.signed_distance(guess.x[:, :3])[0]) >= pb.safe_distance - 1e-6
    assert np.max(pushed_guess(pb).x[:, 2]) < 5.35  # not over the top


def test_a_translation_across_a_zone_keep_out_is_not_convex(iss):
    """A zone keep-out is a keep-out: a pure translation whose straight line crosses one is not the convex
    case, and auto starts from a path that clears it instead of the line."""
    from planner_scp.core.problem import Box
    from planner_scp.guesses.auto import auto_guess

    zone = Box(np.array([10.7, -7.2, 4.6]), np.array([11.1, -6.8, 5.1]))
    free = make_problem(iss, [10.9, -8.0, 4.85], [10.9, -6.0, 4.85], num_knots=30)
    across = make_problem(iss, [10.9, -8.0, 4.85], [10.9, -6.0, 4.85], num_knots=30, zone_keepouts=[zone])
    assert is_convex(free) and not is_convex(across)
    guess, kind = auto_guess(across)
    assert kind != "auto:cold"
    assert np.min(zone.signed_distance(guess.x[:, :3])[0]) >= across.safe_distance - 1e-6
