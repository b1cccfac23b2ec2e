"""choreographer_sim's ROS-free parts: validation, trapezoidal planner, simulator, choreographer rules, zones."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from choreographer_sim import motion
from choreographer_sim.codes import MotionResponse, flight_modes
from choreographer_sim.simulator import LocalizationConfig, Mode, Simulator, rk4_single
from choreographer_sim.trapezoidal import TrapezoidalSettings, facing_quaternion, plan_trapezoidal
from choreographer_sim.validation import check_segment
from choreographer_sim.zones import ZoneSet, boxes_from_flat, default_zones, load_zones
from planner_scp.core.dynamics import rk4_step
from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.core.quaternion import angle_between, from_axis_angle
from planner_scp.files.environment import load_environment
from planner_scp.files.resources import config_dir
from planner_scp.ros.interface import PlanResponse

NOMINAL = flight_modes()["nominal"]
I = (0.0, 0.0, 0.0, 1.0)
START = ((10.9, -7.0, 4.9), I)
GOAL = ((11.4, -6.6, 5.0), tuple(from_axis_angle([0, 0, 1], math.pi / 4)))


def trap(*poses, **kw):
    return plan_trapezoidal(list(poses), TrapezoidalSettings(**kw))


# ----------------------------------------------------------------------------- trapezoidal


def test_trapezoidal_respects_limits_and_ends_at_rest_on_the_goal():
    code, message, seg = trap(START, GOAL)
    assert code is PlanResponse.SUCCESS and seg is not None, message
    np.testing.assert_allclose(seg.position[0], START[0])
    np.testing.assert_allclose(seg.position[-1], GOAL[0], atol=1e-12)
    assert float(angle_between(seg.orientation[-1], np.asarray(GOAL[1]))) < 1e-9
    assert np.max(np.linalg.norm(seg.velocity, axis=1)) <= 0.2 + 1e-9
    assert np.max(np.linalg.norm(seg.accel, axis=1)) <= 0.0175 + 1e-9
    assert np.max(np.linalg.norm(seg.omega, axis=1)) <= 0.1745 + 1e-9
    assert np.max(np.diff(seg.t)) <= 0.5 + 1e-9  # half the 1 Hz control period
    # setpoints integrate into each other (constant acceleration in between)
    p, q, v, _ = seg.sample_many(seg.t[1:] - 1e-9)
    assert np.max(np.linalg.norm(p - seg.position[1:], axis=1)) < 1e-6
    assert np.max(np.linalg.norm(v - seg.velocity[1:], axis=1)) < 1e-6
    assert float(np.max(angle_between(q, seg.orientation[1:]))) < 1e-6
    # translation and rotation are stretched to the same duration (FairRamp): both end together
    d = np.linalg.norm(np.subtract(GOAL[0], START[0]))
    t_lin = d / 0.2 + 0.2 / 0.0175 if d >= 0.2 ** 2 / 0.0175 else 2 * math.sqrt(d / 0.0175)
    assert seg.duration == pytest.approx(t_lin, rel=1e-9)
    assert check_segment(seg, default_zones("iss"), 0.26, NOMINAL).ok


def test_trapezoidal_faceforward_legs_and_special_answers():
    code, _, seg = trap(START, GOAL, faceforward=True)
    assert code is PlanResponse.SUCCESS
    mid = seg.sample(seg.duration / 2)
    # while translating, body +X points along the motion
    direction = np.subtract(GOAL[0], START[0]) / np.linalg.norm(np.subtract(GOAL[0], START[0]))
    np.testing.assert_allclose(mid.orientation, facing_quaternion(direction), atol=1e-6)
    assert trap(START)[0] is PlanResponse.NOT_ENOUGH_STATES
    code, _, seg = trap(START, START)
    assert code is PlanResponse.ALREADY_THERE and len(seg) == 1
    assert trap(START, GOAL, desired_vel=0.0)[0] is PlanResponse.BAD_ARGUMENTS
    code, _, seg = trap(START, GOAL, ((11.4, -6.0, 5.0), I))  # through two waypoints
    assert code is PlanResponse.SUCCESS
    np.testing.assert_allclose(seg.sample(seg.duration).position, [11.4, -6.0, 5.0], atol=1e-12)
    assert np.any(np.all(np.abs(seg.position - np.asarray(GOAL[0])) < 1e-12, axis=1))  # visits the waypoint


# ----------------------------------------------------------------------------- validation


def test_validation_codes():
    zones = default_zones("iss")
    _, _, seg = trap(START, GOAL)
    through = zones.with_keep_outs(boxes_from_flat([11.1, -6.9, 4.8, 11.2, -6.7, 5.1]), ["rack"])
    res = check_segment(seg, through, 0.26, NOMINAL)
    assert res.code is MotionResponse.VIOLATES_KEEP_OUT and "'rack'" in res.message and res.time_s >= 0
    near_wall = ZoneSet((Box.from_corners([10.7, -7.2, 4.7], [11.5, -6.5, 5.2]),), ())
    res = check_segment(seg, near_wall, 0.26, NOMINAL)
    assert res.code is MotionResponse.VIOLATES_KEEP_IN  # the sphere pokes out of the keep-in
    # two overlapping keep-ins form a union the sphere may cross
    union = ZoneSet((Box.from_corners([10.0, -8.0, 4.0], [11.2, -6.0, 6.0]),
                     Box.from_corners([11.0, -8.0, 4.0], [12.0, -6.0, 6.0])), ())
    assert check_segment(seg, union, 0.26, NOMINAL).ok
    assert check_segment(seg, zones, 0.26, flight_modes()["quiet"]).code is MotionResponse.VIOLATES_HARD_LIMIT_VEL
    assert check_segment(seg, zones, 0.26, NOMINAL, faceforward=False).code is \
        MotionResponse.VIOLATES_HARD_LIMIT_ACCEL  # holonomic: accelerations limited to half
    backwards = type(seg)(seg.t[::-1].copy(), seg.position, seg.orientation, seg.velocity, seg.omega, seg.accel,
                          seg.alpha)
    assert check_segment(backwards, zones, 0.26, NOMINAL).code is MotionResponse.VIOLATES_RESAMPLING
    sparse = type(seg)(seg.t * 3.0, seg.position, seg.orientation, seg.velocity, seg.omega, seg.accel, seg.alpha)
    assert check_segment(sparse, zones, 0.26, NOMINAL).code is MotionResponse.VIOLATES_MINIMUM_FREQUENCY
    moving = type(seg)(seg.t, seg.position, seg.orientation, seg.velocity + 0.01, seg.omega, seg.accel, seg.alpha)
    assert check_segment(moving, zones, 0.26, NOMINAL).code is MotionResponse.VIOLATES_STATIONARY_ENDPOINT
    one = trap(START, START)[2]
    assert check_segment(one, zones, 0.26, NOMINAL).code is MotionResponse.VIOLATES_MINIMUM_SETPOINTS


# ----------------------------------------------------------------------------- simulator


def test_fast_plant_integrator_equals_the_core_dynamics():
    robot = load_environment("iss").robot
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(size=6), from_axis_angle(rng.normal(size=3), 0.7), rng.normal(size=3) * 0.2])
    f, m = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.01
    np.testing.assert_allclose(rk4_single(x, f, m, 0.016, robot), rk4_step(x, np.concatenate([f, m]), 0.016, robot),
                               atol=1e-14)


def test_tracking_a_segment_reaches_the_goal():
    robot = load_environment("iss").robot
    _, _, seg = trap(START, GOAL)
    x0 = np.zeros(13)
    x0[0:3], x0[6:10] = START[0], START[1]
    sim = Simulator(robot, x0, force_noise_std=0.02, seed=4)
    sim.execute(seg)
    worst = 0.0
    while True:
        out = sim.step()
        worst = max(worst, out.errors.position)
        if out.segment_done:
            break
    assert abs(out.t - seg.duration) <= sim.dt + 1e-9
    assert worst < 0.02 and sim.mode is Mode.STOP
    assert np.linalg.norm(out.truth[0:3] - np.asarray(GOAL[0])) < 0.01
    assert float(angle_between(out.truth[6:10], np.asarray(GOAL[1]))) < 0.01


def test_localization_drift_and_lost_regions():
    robot = load_environment("iss").robot
    x0 = np.zeros(13)
    x0[0:3], x0[9] = START[0], 1.0
    lost = Box.from_corners([10.8, -7.1, 4.8], [11.0, -6.9, 5.0])  # the robot starts inside
    sim = Simulator(robot, x0, localization=LocalizationConfig(drift_rate=0.01, lost_regions=(lost,),
                                                                lost_drift_rate=0.05), seed=1, initial_mode=Mode.IDLE)
    for _ in range(125):  # 2 s
        out = sim.step()
    assert out.estimate.confidence == 2 and out.estimate.position_std >= 1.0
    assert np.linalg.norm(out.estimate.position - out.truth[0:3]) == pytest.approx(0.1, abs=0.05)
    sim.x[0:3] = [11.5, -6.0, 5.0]  # leave the region: relocalized, only the random-walk drift remains
    out = sim.step()
    assert out.estimate.confidence == 0 and np.linalg.norm(out.estimate.position - out.truth[0:3]) < 0.05


# ----------------------------------------------------------------------------- choreographer rules


def test_code_defaults_equal_the_shipped_params_file():
    data = yaml.safe_load((config_dir() / "choreographer_sim.yaml").read_text())["choreographer"]["ros__parameters"]
    for name, value in data.items():
        assert motion.PARAMETERS[name].default == value, name
        assert type(value) is type(motion.PARAMETERS[name].default), name
    assert set(motion.PARAMETERS) - set(data) == {"keepout_boxes"}  # empty lists cannot go in a params file


def test_plan_limits_follow_astrobee():
    values = {name: spec.default for name, spec in motion.PARAMETERS.items()}
    limits, _ = motion.plan_limits(values, NOMINAL)
    assert limits == {"desired_vel": 0.2, "desired_accel": 0.0175, "desired_omega": 0.1745, "desired_alpha": 0.1745,
                      "desired_rate": 1.0, "faceforward": True, "max_time": 10.0}
    limits, _ = motion.plan_limits({**values, "enable_faceforward": False, "desired_vel": 0.1}, NOMINAL)
    assert limits["desired_accel"] == 0.0175 / 2 and limits["desired_alpha"] == 0.1745 / 2
    assert limits["desired_vel"] == 0.1
    limits, reason = motion.plan_limits({**values, "desired_vel": 0.5}, NOMINAL)
    assert limits is None and "exceeds the 'nominal' flight mode hard limit 0.2" in reason
    assert motion.planner_overrides(values) == {}
    pushed = motion.planner_overrides({**values, "plan_max_iterations": 5, "plan_time_step_s": 0.5,
                                       "plan_num_knots": 0, "plan_initial_guess": "nn"})
    assert pushed == {"max_iterations": 5, "time_step_s": 0.5, "num_knots": 0, "initial_guess": "nn"}
    assert "flight_mode must be one of" in motion.validate_parameter("flight_mode", "warp", flight_modes())
    assert "6 numbers per box" in motion.validate_parameter("keepout_boxes", [1.0, 2.0])
    assert "(or -1" in motion.validate_parameter("plan_max_iterations", 0)
    assert motion.validate_parameter("timeout_plan_deadline", 0.05) is None
    assert "must be positive" in motion.validate_parameter("timeout_plan_deadline", 0.0)


def test_tolerances():
    assert motion.within_tolerance([0, 0, 0], I, [0.04, 0, 0], I, 0.05, 0.0872)
    assert not motion.within_tolerance([0, 0, 0], I, [0.06, 0, 0], I, 0.05, 0.0872)
    assert not motion.within_tolerance([0, 0, 0], I, [0, 0, 0], from_axis_angle([0, 0, 1], 0.1), 0.05, 0.0872)
    assert not motion.within_tolerance([0, 0, 0], I, [math.nan, 0, 0], I, 0.05, 0.0872)
    mon = motion.ToleranceMonitor(NOMINAL, max_time=3.0)
    assert mon.update(0.0, 0.3, 0.0, 0.0, 0.0) is None
    assert mon.update(2.9, 0.3, 0.0, 0.0, 0.0) is None
    assert mon.update(3.0, 0.1, 0.0, 0.0, 0.0) is None  # dropped below: the clock restarts
    assert mon.update(4.0, 0.3, 0.0, 0.0, 0.0) is None
    code, message = mon.update(7.0, 0.3, 0.0, 0.0, 0.0)
    assert code is MotionResponse.TOLERANCE_VIOLATION_POSITION and "0.25" in message
    assert motion.ToleranceMonitor(NOMINAL).update(9.0, 0.0, 0.0, 5.0, 5.0) is None  # vel/omega tolerances are off


def test_zone_files(tmp_path):
    zones = load_zones(config_dir() / "zones" / "iss.yaml")
    # Astrobee's ISS zones: 26 keep-in boxes (the JEM: boxes 7 and 8) and the 4 JEM keep-outs
    assert len(zones.keep_in) == 26 and len(zones.keep_out) == 4 and zones.keep_out_names[0] == "jem_aft_stbd"
    main, aft = zones.keep_in[6], zones.keep_in[7]
    np.testing.assert_allclose([*main.lo, *main.hi], [9.8595, -9.2365, 3.7831, 11.9950, -2.7532, 5.9180])
    np.testing.assert_allclose([*aft.lo, *aft.hi], [9.5359, -11.6365, 3.7506, 12.3359, -9.2365, 5.9506])
    np.testing.assert_allclose(zones.keep_out[2].lo, [9.5142, -10.5559, 4.5099])  # JEM keep-out 3, by the dock
    jem = load_environment("iss").keep_in  # the environment's box is the JEM's bounding box, not the union
    np.testing.assert_allclose([*jem.lo, *jem.hi], [*aft.lo, *aft.hi[:1], main.hi[1], aft.hi[2]], atol=1e-3)
    default = default_zones("iss")  # the choreographer's default (zones_file empty)
    assert default.keep_in_names == zones.keep_in_names and default.keep_out_names == zones.keep_out_names
    np.testing.assert_array_equal([b.lo for b in default.keep_in], [b.lo for b in zones.keep_in])
    assert len(load_zones(config_dir() / "zones" / "granite.yaml").keep_in) == 1
    flipped = tmp_path / "z.yaml"
    flipped.write_text("keepin: [{min: [0, 0, 0], max: [2, 2, 2]}]\nkeepout: [{min: [1, 0.5, 1], max: [0.5, 1, 0.2]}]\n")
    box = load_zones(flipped).keep_out[0]
    np.testing.assert_allclose([*box.lo, *box.hi], [0.5, 0.5, 0.2, 1, 1, 1])  # corners in any order
    with pytest.raises(ProblemError, match="multiple of 6"):
        boxes_from_flat([1.0] * 7)


def test_bad_zone_file(tmp_path):
    bad = tmp_path / "z.yaml"
    bad.write_text("keepout: [{min: [0, 0, 0], max: [1, 1, 1]}]\n")
    with pytest.raises(ProblemError, match="at least one keep-in"):
        load_zones(bad)
    bad.write_text("keepin: [{min: [0, 0, 0], max: [0, 1, 1]}]\n")
    with pytest.raises(ProblemError, match="positive size"):
        load_zones(bad)
    bad.write_text("keepins: []\n")
    with pytest.raises(ProblemError, match="unknown key"):
        load_zones(bad)


@pytest.mark.ros
def test_trapezoidal_segments_survive_the_wire_for_many_moves():
    """Setpoint times stay distinct after nanosecond rounding and accelerations integrate into the
    next setpoint, for seeded random moves (a near-duplicate time once slipped through)."""
    from planner_scp.ros import convert as rc

    rng = np.random.default_rng(7)
    zones = default_zones("iss")
    for _ in range(25):
        p0 = rng.uniform([10.2, -9.0, 4.2], [11.6, -3.0, 5.5])
        p1 = p0 + rng.normal(size=3) * rng.uniform(0.05, 1.0)
        q1 = from_axis_angle(rng.normal(size=3), rng.uniform(0.0, 2.0))
        for faceforward in (False, True):
            code, message, seg = trap((p0, I), (np.clip(p1, [10.0, -11.0, 4.1], [12.0, -3.1, 5.6]), q1),
                                      faceforward=faceforward)
            if code is PlanResponse.ALREADY_THERE:
                continue
            assert code is PlanResponse.SUCCESS, message
            wire = rc.msg_to_segment(rc.segment_to_msg(seg, rc.ns_to_stamp(0)))
            assert np.min(np.diff(wire.t)) > 1e-7
            assert check_segment(wire, zones, 0.0, NOMINAL, faceforward=True).ok
            p, q, v, _ = seg.sample_many(seg.t[1:] - 1e-12)
            assert np.max(np.linalg.norm(p - seg.position[1:], axis=1)) < 1e-6
            assert np.max(np.linalg.norm(v - seg.velocity[1:], axis=1)) < 1e-6
            assert float(np.max(angle_between(q, seg.orientation[1:]))) < 1e-6
