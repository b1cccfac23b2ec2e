"""The keep-out linearisation: tangents outside a box, one consistent face for the knots inside it."""

from dataclasses import replace

import numpy as np
from conftest import make_problem

from planner_scp.core.collision import linearize_keepouts
from planner_scp.core.problem import Box

# a 0.8 m box across the module, centred on the straight line HOME -> beyond it (the mission's T15)
BOX = ([10.5, -6.85, 4.5], [11.3, -6.05, 5.3])
START, GOAL = [10.9, -7.5, 4.9], [10.9, -5.4, 4.9]


def _face_normal(problem):
    line = np.linspace(problem.start.position, problem.goal.position, 41)
    sd, grad = linearize_keepouts(problem, line)
    inside = problem.obstacles[0].signed_distance(line)[0] < 0
    normals = np.unique(grad[inside, 0], axis=0)
    assert len(normals) == 1  # one face for every knot inside
    assert np.all(sd[inside, 0] <= problem.obstacles[0].signed_distance(line[inside])[0] + 1e-12)  # conservative
    return tuple(normals[0])


def _keep_in(iss, lo, hi):
    return replace(iss, keep_in=Box(np.array(lo, float), np.array(hi, float)))


def test_the_knots_inside_leave_by_a_side_face_not_the_entry_or_exit(iss):
    env = _keep_in(iss, [9.0, -9.5, 3.5], [12.8, -3.0, 6.3])  # room on every side
    normal = _face_normal(make_problem(env, START, GOAL, obstacles=[BOX], num_knots=40))
    assert normal[1] == 0 and abs(normal[0]) + abs(normal[2]) == 1  # not the y faces the line crosses


def test_a_face_whose_clearance_plane_is_beyond_the_keep_in_is_not_taken(iss):
    # the robot centre's ceiling (keep-in less radius and margin) is 0.24 m above the box: less than the
    # safe distance (0.31 m) over the top;
    # the floor and the +x wall leave room, and the line is nearer the top than any other side
    env = _keep_in(iss, [9.0, -9.5, 3.5], [12.8, -3.0, 5.55 + 0.26])
    problem = make_problem(env, [10.9, -7.5, 5.0], [10.9, -5.4, 5.0], obstacles=[BOX], num_knots=40)
    open_env = _keep_in(iss, [9.0, -9.5, 3.5], [12.8, -3.0, 6.3])
    assert _face_normal(make_problem(open_env, [10.9, -7.5, 5.0], [10.9, -5.4, 5.0], obstacles=[BOX],
                                     num_knots=40)) == (0, 0, 1)  # with room, the top is the least push
    assert _face_normal(problem) != (0, 0, 1)


def test_a_face_facing_another_keep_out_across_a_narrow_gap_is_not_taken(iss):
    env = _keep_in(iss, [9.0, -9.5, 3.5], [12.8, -3.0, 6.3])
    start, goal = [10.9, -7.5, 5.0], [10.9, -5.4, 5.0]
    notch = Box(np.array([9.0, -9.5, 5.8]), np.array([12.8, -3.0, 6.3]))  # 0.5 m above the box: < 2 x 0.31 m
    far = Box(np.array([9.0, -3.5, 3.5]), np.array([12.8, -3.2, 6.3]))  # beyond the goal, not over the box
    open_top = make_problem(env, start, goal, obstacles=[BOX], zone_keepouts=[far], num_knots=40)
    assert _face_normal(open_top) == (0, 0, 1)
    under_notch = make_problem(env, start, goal, obstacles=[BOX], zone_keepouts=[notch], num_knots=40)
    assert _face_normal(under_notch) != (0, 0, 1)


def test_equal_pushes_go_to_the_side_with_more_room(iss):
    # through the box's centre every side needs the same push; the keep-in leaves most room below
    env = _keep_in(iss, [10.5 - 0.31 - 0.3, -9.5, 3.0], [11.3 + 0.31 + 0.3, -3.0, 5.3 + 0.31 + 0.3])
    problem = make_problem(env, START, GOAL, obstacles=[BOX], num_knots=40)
    assert _face_normal(problem) == (0, 0, -1)


def test_a_line_that_cuts_a_corner_leaves_round_that_corner(iss):
    # the line enters by the -x face and leaves by the +y face: the knots inside go out through one of
    # those two, not through -y or +x, which lead the long way round
    env = _keep_in(iss, [9.0, -9.5, 3.5], [12.8, -3.0, 6.3])
    box = ([10.9, -6.9, 4.6], [11.3, -6.5, 5.2])
    problem = make_problem(env, [10.3, -7.6, 4.9], [11.6, -5.9, 4.9], obstacles=[box], num_knots=60)
    assert _face_normal(problem) in {(-1, 0, 0), (0, 1, 0)}


def test_a_keep_out_beside_the_box_does_not_close_the_way_over_it(iss):
    # a second box touching the first's +x face and reaching higher: it is beside the top's way, not over it
    env = _keep_in(iss, [9.0, -9.5, 3.5], [12.8, -3.0, 6.3])
    start, goal = [10.9, -7.5, 5.0], [10.9, -5.4, 5.0]
    beside = Box(np.array([11.3, -6.85, 4.5]), np.array([11.6, -6.05, 5.8]))
    problem = make_problem(env, start, goal, obstacles=[BOX], zone_keepouts=[beside], num_knots=40)
    assert _face_normal(problem) == (0, 0, 1)  # the least push, as without the neighbour
