"""Astrobee's zones, planned and validated with one geometry (planner_scp/ros/zones.py).

The JEM keep-in is the union of Astrobee's boxes 7 (main) and 8 (aft, dock): for y > -9.2365 it spans
x 9.8595..11.995 and z 3.7831..5.918 only, so its bounding box holds strips the union excludes. A
plan through such a strip passed the old bounding-box planner and fails Astrobee's validator; the
planner now keeps out of the union's notches (for each side of the strip), the validator checks the
union exactly at Astrobee's 0.30 m inflation, and a plan the planner returns always passes it.
"""

from __future__ import annotations

import numpy as np
import pytest
from ros_helpers import hard_timeout

from choreographer_sim.codes import MotionResponse, flight_modes
from choreographer_sim.validation import check_segment
from choreographer_sim.zones import default_zones
from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.core.segment import Segment
from planner_scp.files.resources import config_dir
from planner_scp.files.zones import load_zone_file
from planner_scp.learning.runtime.features import encode
from planner_scp.ros import zones as Z
from planner_scp.ros.interface import GoalId
from planner_scp.ros.params import PlannerSettings
from planner_scp.ros.requests import PlanRequest, PoseIn, Zones, build_problem, zones_from_file
from planner_scp.scp.gusto import plan

Q = (0.0, 0.0, 0.0, 1.0)
NOMINAL = flight_modes("iss")["nominal"]
ISS = load_zone_file(config_dir() / "zones" / "iss.yaml")
ZONES = zones_from_file(ISS)
MAIN, AFT = ISS.keep_in[6], ISS.keep_in[7]
#: moves whose straight line cuts a strip of the JEM's bounding box outside the union (x low, x high side)
ACROSS = {"x_low": ((9.95, -9.6, 4.15), (10.2, -8.0, 4.5)), "x_high": ((11.95, -9.6, 4.1), (11.65, -8.3, 4.5))}
SETTINGS = PlannerSettings.from_parameters({"num_knots": 30, "initial_guess": "cold"})


def _request(a, b) -> PlanRequest:
    return PlanRequest(GoalId(1, 0), "world", (PoseIn(tuple(a), Q), PoseIn(tuple(b), Q)))


def _line(a, b, n: int = 30) -> Segment:
    """A slow straight segment a -> b (1 s setpoints, at rest at the end)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.arange(n + 1, dtype=float)
    pos = a + (b - a) * (t / n)[:, None]
    vel = np.tile((b - a) / n, (n + 1, 1))
    vel[-1] = 0.0
    z = np.zeros((n + 1, 3))
    return Segment(t, pos, np.tile(Q, (n + 1, 1)), vel, z, z.copy(), z.copy())


def test_the_jem_union_has_four_notches_and_the_sphere_test_is_exact():
    notches = Z.complement_boxes([MAIN, AFT])
    assert len(notches) == 4
    # all of them beside the main module (y > -9.2365), none in the aft end
    assert all(b.lo[1] == pytest.approx(MAIN.lo[1]) and b.hi[1] == pytest.approx(MAIN.hi[1]) for b in notches)
    r = Z.ASTROBEE_ZONE_INFLATION_M
    for x, inside in ((MAIN.lo[0] + r + 1e-3, True), (MAIN.lo[0] + r - 1e-3, False),  # main module, x low wall
                      (MAIN.hi[0] - r - 1e-3, True), (MAIN.hi[0] - r + 1e-3, False)):
        assert Z.sphere_in_union(np.array([[x, -7.0, 4.85]]), ISS.keep_in, r)[0] == inside, x
    # the same x is fine in the wider aft end, far enough from the corner
    assert Z.sphere_in_union(np.array([[MAIN.lo[0] + r - 1e-3, -9.6, 4.2]]), ISS.keep_in, r)[0]
    # the notch's edge, seen from the aft end: exact Euclidean distance
    corner = np.array([[MAIN.lo[0], MAIN.lo[1] - r - 1e-3, 4.5]])  # below the notch x < 9.8595, y > -9.2365
    assert Z.sphere_in_union(corner, ISS.keep_in, r)[0]
    assert not Z.sphere_in_union(corner + [0, 2e-3, 0], ISS.keep_in, r)[0]


@pytest.mark.parametrize("side", ["x_low", "x_high"])
def test_the_validator_rejects_the_strip_on_each_side_and_accepts_the_union(side):
    zones = default_zones("iss")
    a, b = ACROSS[side]
    bad = check_segment(_line(a, b), zones, 0.30, NOMINAL)
    assert bad.code is MotionResponse.VIOLATES_KEEP_IN, bad.message
    # just inside the union, 1 mm beyond the inflation from the main module's wall: valid; 2 mm less: not
    wall = MAIN.lo[0] + 0.30 if side == "x_low" else MAIN.hi[0] - 0.30
    sign = 1.0 if side == "x_low" else -1.0
    ok = _line((wall + sign * 1e-3, -8.8, 4.8), (wall + sign * 1e-3, -7.0, 4.8))
    assert check_segment(ok, zones, 0.30, NOMINAL).ok
    near = _line((wall - sign * 1e-3, -8.8, 4.8), (wall - sign * 1e-3, -7.0, 4.8))
    assert check_segment(near, zones, 0.30, NOMINAL).code is MotionResponse.VIOLATES_KEEP_IN


@pytest.mark.parametrize("side", ["x_low", "x_high"])
def test_the_planner_keeps_out_of_the_strip_and_its_plan_validates(side):
    zones = default_zones("iss")
    a, b = ACROSS[side]
    problem = build_problem(_request(a, b), SETTINGS, ZONES)
    assert problem.obstacles == () and len(problem.zone_keepouts) >= 1  # the notches are zone keep-outs
    result = plan(problem, SETTINGS.gusto_config(), "cold")
    assert result.solved, result.message
    seg = Segment.from_trajectory(result.trajectory, problem.robot, 1.0)
    verdict = check_segment(seg, zones, 0.30, NOMINAL)
    assert verdict.ok, verdict.message
    # what the bounding-box keep-in gave before: a plan Astrobee's validator rejects
    old = build_problem(_request(a, b), SETTINGS, Zones())
    result_old = plan(old, SETTINGS.gusto_config(), "cold")
    seg_old = Segment.from_trajectory(result_old.trajectory, old.robot, 1.0)
    assert check_segment(seg_old, zones, 0.30, NOMINAL).code is MotionResponse.VIOLATES_KEEP_IN


def test_a_plan_the_planner_returns_always_passes_the_validator():
    rng = np.random.default_rng(7)
    zones = default_zones("iss")
    lo, hi = np.array([10.0, -10.2, 4.0]), np.array([11.8, -6.0, 5.6])
    tried = solved = 0
    while solved < 5 and tried < 40:
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        tried += 1
        try:
            problem = build_problem(_request(a, b), SETTINGS, ZONES)
        except ProblemError as exc:  # an end that breaks the zones is refused: try another
            assert "breaks the zones" in str(exc) or "keep-in" in str(exc), exc
            problem = None
        if problem is None:
            continue
        result = plan(problem, SETTINGS.gusto_config(), "cold")
        if not result.solved:
            continue
        seg = Segment.from_trajectory(result.trajectory, problem.robot, 1.0)
        if Z.check_positions(seg.sample_many(Z.resample_times(seg.t))[0], ISS.keep_in, ISS.keep_out, 0.30):
            # the node's own check catches it and plans again with every zone keep-out (or fails)
            full = build_problem(_request(a, b), SETTINGS, ZONES, all_zone_keepouts=True)
            result = plan(full, SETTINGS.gusto_config(), result.trajectory)
            seg = Segment.from_trajectory(result.trajectory, problem.robot, 1.0)
        verdict = check_segment(seg, zones, 0.30, NOMINAL)
        assert not result.solved or verdict.ok, (a, b, verdict.message)
        solved += 1
    assert solved == 5


def test_static_zones_are_not_the_networks_obstacle():
    """HOME -> T16 spans the JEM's two boxes: the plan carries zone keep-outs, but the MLP is told of no obstacle
    (TransOnly stays TransOnly); a virtual obstacle is the one it sees."""
    home, t16 = (10.9, -7.5, 4.9), (11.1, -9.6, 4.8)
    problem = build_problem(_request(home, t16), SETTINGS, ZONES)
    assert problem.zone_keepouts and problem.obstacles == ()
    features, _ = encode(problem)
    np.testing.assert_array_equal(features[17:20], 0.0)  # the no-obstacle sentinel
    box = Box.from_corners([10.825, -8.775, 4.675], [11.175, -8.425, 5.025])
    with_box = build_problem(_request(home, t16), SETTINGS, Zones(ZONES.keep_in, ZONES.keep_out, (box,),
                                                                  ZONES.keep_out_names))
    np.testing.assert_allclose(encode(with_box)[0][14:20], [*box.center, *box.size])
    assert len(with_box.keep_outs) == len(with_box.zone_keepouts) + 1


def test_only_the_zone_keep_outs_near_the_move_go_into_the_first_plan():
    # HOME -> T01 inside the main module: one convex keep-in box, no notch, the far keep-out left out
    pz = ZONES.planning(np.array([10.9, -7.5, 4.9]), np.array([11.5, -6.5, 4.9]), SETTINGS, ISS.keep_in[0])
    assert pz.notches == 0 and pz.keep_outs == () and len(pz.other_keep_outs) == 1
    assert pz.names == ("jem_mid_port",)
    # the keep-in box is the main module shrunk by zone_inflation - robot_radius
    np.testing.assert_allclose(pz.keep_in.lo, MAIN.lo + 0.04)


@pytest.mark.ros
def test_the_node_plans_again_with_every_zone_keep_out_when_the_first_plan_breaks_one(monkeypatch):
    """With the relevance filter made to leave every zone keep-out out of the first plan, that plan crosses
    the strip; the node's own zone check sees it and plans again with all of them: the answer validates."""
    from functools import partial

    from test_planner_node import Harness

    from planner_scp.ros import requests
    from planner_scp.ros.env import reserve_domain_id
    from planner_scp.ros.runtime import RosRuntime

    monkeypatch.setattr(requests, "planning_zones", partial(Z.planning_zones, relevance_margin=-10.0))
    a, b = ACROSS["x_low"]
    with hard_timeout(60), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=30, initial_guess="cold")
        st, msg = h.answer(h.send([(a, Q), (b, Q)]), timeout_s=30)  # the segment may trail its status
        assert st["response"] == "1", st
        assert "keep-in zones" in st["zone_replan"] and int(st["zone_keep_outs"]) >= 1
        from planner_scp.ros import convert as rc
        seg = rc.msg_to_segment(msg)
        assert check_segment(seg, default_zones("iss"), 0.30, NOMINAL).ok


def test_the_undock_cannot_be_a_validated_move():
    """Astrobee's dock (JPM berth 1) is 0.22 m from JEM keep-out 3 and 0.28 m from the union's wall: a validated
    MOVE out of it fails, which is why the mission undocks with the dock action's own, unvalidated, straight move."""
    dock, undock = (9.816, -9.806, 4.293), (10.5, -9.25, 4.5)
    d = Z.box_distances(np.array([dock]), ISS.keep_out)[0]
    assert d[2] == pytest.approx(0.2169, abs=1e-3)
    verdict = check_segment(_line(dock, undock), default_zones("iss"), 0.30, NOMINAL)
    assert verdict.code is MotionResponse.VIOLATES_KEEP_OUT and "jem_aft_port" in verdict.message
