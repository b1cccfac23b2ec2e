"""Cold start shape, and the feasibility check catching what it must catch."""

import numpy as np

from planner_scp.core.feasibility import check
from planner_scp.core.quaternion import angle_between
from planner_scp.core.trajectory import Trajectory
from planner_scp.guesses.cold import cold_guess
from planner_scp.scp.gusto import plan


def test_cold_guess_is_straight_line_with_slerp(iss_rotation):
    g = cold_guess(iss_rotation)
    N = iss_rotation.num_knots
    assert g.x.shape == (N + 1, 13) and g.u.shape == (N, 6) and np.all(g.u == 0)
    r = g.x[:, :3]
    d = iss_rotation.goal.position - iss_rotation.start.position
    assert np.allclose(r[0], iss_rotation.start.position) and np.allclose(r[-1], iss_rotation.goal.position)
    assert np.allclose(np.cross(r - r[0], d), 0.0, atol=1e-12)  # collinear
    assert np.allclose(np.diff(r, axis=0), d / N)  # uniform in time
    q = g.x[:, 6:10]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    total = angle_between(q[0], q[-1])
    steps = angle_between(q[:-1], q[1:])
    assert np.allclose(steps, total / N, atol=1e-9)  # constant-rate slerp
    assert np.all(g.x[:, 3:6] == 0) and np.all(g.x[:, 10:13] == 0)


def test_check_flags_tampered_trajectories(iss_obstacle):
    res = plan(iss_obstacle)
    assert res.solved and check(iss_obstacle, res.trajectory).feasible
    t, x, u = res.trajectory.t, res.trajectory.x.copy(), res.trajectory.u.copy()
    u_big = u.copy()
    u_big[5, :3] = [1.2 * iss_obstacle.limits.f_max, 0.0, 0.0]
    tampered = {
        "force": (x, u_big),
        "keep_out": (x, u),
        "goal_position": (x, u),
        "dynamics_position": (x, u),
    }
    x_ko = x.copy()
    x_ko[15, :3] = iss_obstacle.obstacles[0].center
    tampered["keep_out"] = (x_ko, u)
    x_goal = x.copy()
    x_goal[-1, 0] += 0.2
    tampered["goal_position"] = (x_goal, u)
    x_dyn = x.copy()
    x_dyn[10, 1] += 0.05
    tampered["dynamics_position"] = (x_dyn, u)
    for name, (xx, uu) in tampered.items():
        rep = check(iss_obstacle, Trajectory(t, xx, uu))
        assert name in rep.failures, (name, rep.failures)
    nan = x.copy()
    nan[3, 3] = np.nan
    assert check(iss_obstacle, Trajectory(t, nan, u)).failures == ["finite"]
