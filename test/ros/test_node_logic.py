"""The planner node's ROS-free rules: parameters, goal checks, problem building, segments, conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.core.result import PlanResult, PlanStatus
from planner_scp.core.segment import Segment
from planner_scp.files.environment import load_environment
from planner_scp.files.resources import config_dir
from planner_scp.ros.guess_policy import choose_initial_guess, preload_initial_guess
from planner_scp.ros.interface import GoalId, PlanResponse, level_for
from planner_scp.ros.params import PARAMETERS, PlannerSettings, params_yaml, validate_parameter
from planner_scp.ros.requests import (
    PlanRequest,
    PoseIn,
    Zones,
    already_there,
    build_problem,
    check_request,
    response_for,
)
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan

START = PoseIn((10.9, -7.0, 4.9), (0.0, 0.0, 0.0, 1.0))
GOAL = PoseIn((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))


def request(*poses: PoseIn, frame: str = "world") -> PlanRequest:
    return PlanRequest(GoalId(1, 2), frame, tuple(poses))


def test_the_shipped_params_file_is_the_schema_and_solver_defaults_are_gustos():
    text = (config_dir() / "planner_scp.yaml").read_text()
    assert text == params_yaml(), "config/planner_scp.yaml is stale: python -m planner_scp.ros.params > it"
    values = yaml.safe_load(text)["planner_scp"]["ros__parameters"]
    assert set(values) == set(PARAMETERS)
    gusto = GustoConfig()
    for name, spec in PARAMETERS.items():
        assert values[name] == spec.default, name
        assert type(values[name]) is type(spec.default), f"{name}: write {spec.default!r} with its type"
        assert validate_parameter(name, spec.default) is None, name
        if spec.gusto_field and name != "max_time":  # the node's own time budget; the core has none
            assert spec.default == getattr(gusto, spec.gusto_field), name
    assert PlannerSettings.from_parameters({}).gusto_config() == gusto.with_overrides({"time_limit_s": 10.0})


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("max_iterations", 0, "max_iterations must be an integer in [1, 1000], got 0"),
    ("max_iterations", 2.0, "max_iterations must be a int"),
    ("max_iterations", True, "must be a int"),
    ("num_knots", 3, "[4, 2000] (or 0)"),
    ("time_step_s", 0.0, "time_step_s must be in (0, 10]"),
    ("desired_rate", 0.5, "desired_rate must be in [1, 62.5]"),
    ("max_time", -1.0, "must be in [0, 3600]"),
    ("initial_guess", "warm", "must be one of cold, nn, auto"),
    ("environment", "moon", "cannot load environment 'moon'"),
    ("model_path", "/no/such/model.pt", "does not exist"),
    ("osqp_eps_abs", math.inf, "must be finite"),
    ("osqp_fallback", "gurobi", "must be one of , clarabel"),
    ("clearance", "0.1", "clearance must be a double"),
    ("no_such_parameter", 1, "unknown parameter"),
])
def test_bad_parameter_values_are_rejected_with_the_reason(name, value, reason):
    got = validate_parameter(name, value)
    assert got is not None and reason in got, got


def test_model_path_is_a_weights_and_sidecar_prefix(tmp_path):
    prefix = tmp_path / "m"
    (tmp_path / "m.pt").write_bytes(b"")
    assert "m.json missing" in validate_parameter("model_path", str(prefix))
    (tmp_path / "m.json").write_text("{}")
    for name in (str(prefix), str(prefix) + ".pt", str(prefix) + ".json"):
        assert validate_parameter("model_path", name) is None, name


def test_settings_snapshot_and_gusto_config():
    s = PlannerSettings.from_parameters({"max_iterations": 7, "osqp_eps_abs": 1e-4, "max_time": 2})
    assert s.max_iterations == 7 and s.max_time == 2.0 and isinstance(s.max_time, float)
    cfg = s.gusto_config()
    assert cfg.max_iterations == 7 and cfg.osqp_eps_abs == 1e-4 and cfg.time_limit_s == 2.0
    with pytest.raises(ProblemError, match="max_iterations"):
        PlannerSettings.from_parameters({"max_iterations": -3})
    assert cfg.dual_warm_start and cfg.dual_restart  # the core's defaults
    flight = PlannerSettings.from_parameters({"dual_warm_start": False, "dual_restart": False}).gusto_config()
    assert not flight.dual_warm_start and not flight.dual_restart
    with pytest.raises(ProblemError, match="dual_warm_start must be a bool"):
        PlannerSettings.from_parameters({"dual_warm_start": 1})
    assert cfg.osqp_fallback == ""
    assert PlannerSettings.from_parameters({"osqp_fallback": "clarabel"}).gusto_config().osqp_fallback == "clarabel"
    core = GustoConfig()
    assert cfg.equality_start == core.equality_start and cfg.equality_start_max_knots == core.equality_start_max_knots
    assert cfg.newton_restart == core.newton_restart and cfg.lazy_trust_region == core.lazy_trust_region
    off = PlannerSettings.from_parameters({"equality_start": False, "equality_start_max_knots": 50}).gusto_config()
    assert not off.equality_start and off.equality_start_max_knots == 50
    with pytest.raises(ProblemError, match="equality_start must be a bool"):
        PlannerSettings.from_parameters({"equality_start": "yes"})
    with pytest.raises(ProblemError, match="equality_start_max_knots"):
        PlannerSettings.from_parameters({"equality_start_max_knots": -1})


@pytest.mark.parametrize(("req", "code", "text"), [
    (request(), PlanResponse.NOT_ENOUGH_STATES, "at least 2 poses"),
    (request(START), PlanResponse.NOT_ENOUGH_STATES, "got 1"),
    (request(START, GOAL, frame="map"), PlanResponse.BAD_ARGUMENTS, "frame_id is 'map'"),
    (request(START, PoseIn(GOAL.position, GOAL.orientation, "body")), PlanResponse.BAD_ARGUMENTS, "poses[1] frame_id"),
    (request(START, PoseIn((11.0, math.nan, 5.0), GOAL.orientation)), PlanResponse.BAD_ARGUMENTS,
     "poses[1].position is not finite"),
    (request(PoseIn(START.position, (0.0, 0.0, math.inf, 1.0)), GOAL), PlanResponse.BAD_ARGUMENTS,
     "poses[0].orientation is not finite"),
    (request(START, PoseIn(GOAL.position, (0.0, 0.0, 0.0, 0.9))), PlanResponse.BAD_ARGUMENTS, "norm 0.9"),
    (request(START, PoseIn(GOAL.position, (0.0, 0.0, 0.0, 0.0))), PlanResponse.BAD_ARGUMENTS, "unit quaternion"),
])
def test_malformed_requests(req, code, text):
    rej = check_request(req)
    assert rej is not None and rej.code is code and text in rej.message, rej


def test_a_fallback_that_is_not_installed_is_rejected_at_once(monkeypatch):
    import sys

    assert validate_parameter("osqp_fallback", "clarabel") is None
    monkeypatch.setitem(sys.modules, "clarabel", None)  # as if the extra were not installed
    assert "pip install" in validate_parameter("osqp_fallback", "clarabel")
    assert validate_parameter("osqp_fallback", "") is None


def test_well_formed_request_and_already_there():
    assert check_request(request(START, GOAL)) is None
    assert check_request(request(START, PoseIn(GOAL.position, GOAL.orientation, "world"))) is None
    assert already_there(request(START, PoseIn((10.9005, -7.0, 4.9), START.orientation)))
    assert not already_there(request(START, GOAL))


def test_build_problem_follows_settings_and_zones():
    s = PlannerSettings.from_parameters({"num_knots": 0, "time_step_s": 0.5, "robot_radius": 0.2})
    keep_in = (Box.from_corners([10.0, -8.0, 4.0], [12.0, -5.0, 6.0]), Box.from_corners([10.5, -9.0, 4.5], [11.5, -7.5, 5.5]))
    keep_out = (Box.from_corners([10.95, -6.95, 4.3], [11.05, -6.85, 4.4]),)
    obstacle = (Box.from_corners([11.5, -6.0, 4.5], [11.6, -5.9, 4.6]),)
    p = build_problem(request(START, GOAL), s, Zones(keep_in, keep_out, obstacle))
    assert p.num_knots == math.ceil(p.horizon_s / 0.5 - 1e-9) and p.robot_radius == 0.2
    # START and GOAL both lie in the first keep-in box: that box (inside the union) bounds the plan, shrunk by
    # zone_inflation - robot_radius so that the planner's own wall margin (the radius) keeps the inflation
    np.testing.assert_allclose(p.environment.keep_in.lo, [10.1, -7.9, 4.1])
    np.testing.assert_allclose(p.environment.keep_in.hi, [11.9, -5.1, 5.9])
    # the static keep-out near the move is a zone keep-out, grown by the inflation beyond the planner's own margin
    # (0.30 - 0.2 - 0.05 m); the virtual obstacle is the obstacle a guess sees
    assert len(p.zone_keepouts) == 1 and p.obstacles == obstacle and p.keep_outs[0] is obstacle[0]
    np.testing.assert_allclose(p.zone_keepouts[0].lo, keep_out[0].lo - 0.05)
    # ends in different boxes: the keep-ins' bounding box around the move, the union's notches as keep-outs
    across = build_problem(request(START, PoseIn((11.0, -8.6, 5.0), START.orientation)), s, Zones(keep_in, keep_out))
    np.testing.assert_allclose(across.environment.keep_in.lo, [10.1, -8.9, 4.1])
    notch = across.zone_keepouts[:-1] if across.zone_keepouts else ()
    assert len(across.zone_keepouts) >= 2 and all(b.hi[1] <= -8.0 + 0.05 + 1e-9 for b in notch)  # y < -8: box 2 only
    fixed = PlannerSettings.from_parameters({"horizon_rule": "fixed", "horizon_s": 30.0, "num_knots": 40})
    p2 = build_problem(request(START, GOAL), fixed, Zones())
    env_box = load_environment("iss").keep_in
    assert p2.horizon_s == 30.0 and p2.num_knots == 40
    np.testing.assert_allclose(p2.environment.keep_in.lo, env_box.lo + 0.04)  # no zones: the environment's box
    with pytest.raises(ProblemError, match="time_step_s"):
        build_problem(request(START, GOAL), PlannerSettings.from_parameters(
            {"num_knots": 0, "time_step_s": 0.001}), Zones())
    with pytest.raises(ProblemError, match="goal.position"):
        build_problem(request(START, PoseIn((30.0, -6.8, 5.0), GOAL.orientation)), s, Zones())
    with pytest.raises(ProblemError, match="goal breaks the zones.*keepout_0"):  # a goal by a keep-out zone
        build_problem(request(START, PoseIn((11.0, -6.9, 4.6), GOAL.orientation)), s, Zones(keep_in, keep_out))


def test_response_codes_never_report_a_failure_as_zero():
    mapping = {PlanStatus.SOLVED: PlanResponse.SUCCESS, PlanStatus.INVALID_INPUT: PlanResponse.BAD_ARGUMENTS,
               PlanStatus.CANCELLED: PlanResponse.CANCELLED, PlanStatus.FAILED: PlanResponse.NO_PATH_EXISTS,
               PlanStatus.INFEASIBLE: PlanResponse.NO_PATH_EXISTS, PlanStatus.MAX_ITERATIONS: PlanResponse.NO_PATH_EXISTS}
    for status, code in mapping.items():
        got, message = response_for(PlanResult(status=status, message="why"))
        assert got is code and "why" in message
    assert level_for(PlanResponse.SUCCESS) == 0 and level_for(PlanResponse.ALREADY_THERE) == 0
    assert level_for(PlanResponse.PREEMPTED) == 1 and level_for(PlanResponse.CANCELLED) == 1
    assert level_for(PlanResponse.BAD_ARGUMENTS) == 2


def test_cold_guess_passes_through_and_a_missing_learned_guess_falls_back(monkeypatch):
    p = build_problem(request(START, GOAL), PlannerSettings.from_parameters({"num_knots": 20}), Zones())
    assert choose_initial_guess(p, "cold") == ("cold", "cold", "")
    from planner_scp.guesses import registry

    def broken(problem):
        raise FileNotFoundError("model.pt")

    registry.load_plugins()
    monkeypatch.setitem(registry._PROVIDERS, "nn", broken)
    guess, kind, note = choose_initial_guess(p, "nn")
    assert guess == "cold" and kind == "cold" and "FileNotFoundError" in note


def test_preload_loads_the_learned_model_once_and_a_broken_one_is_a_note(monkeypatch, tmp_path):
    from planner_scp.learning.runtime import warm_start as ws

    loaded: list[str] = []
    real = ws.load_model
    monkeypatch.setattr(ws, "load_model", lambda key: loaded.append(key) or real(key))
    monkeypatch.setattr(ws, "_CACHE", {})
    assert preload_initial_guess("cold") == "" and loaded == []
    assert preload_initial_guess("nn_set") == ""
    assert loaded == [str(ws.default_set_model_path())]
    p = build_problem(request(START, GOAL), PlannerSettings.from_parameters({"num_knots": 20}), Zones())
    guess, kind, note = choose_initial_guess(p, "nn_set")
    assert kind == "nn_set" and note == "" and guess.is_finite()
    assert len(loaded) == 1  # the first plan loads nothing more
    note = preload_initial_guess("nn", str(tmp_path / "missing"))
    assert "nn initial guess not loaded" in note and "fall back to cold" in note
    with pytest.raises(ValueError, match="unknown initial guess kind 'rrt'"):
        ws.preload("rrt")


def test_segment_from_a_gusto_trajectory(iss_translation):
    result = plan(iss_translation)
    assert result.solved, result.message
    robot = iss_translation.robot
    seg = Segment.from_trajectory(result.trajectory, robot, min_rate_hz=1.0)
    n = iss_translation.num_knots
    assert len(seg) == n + 1 and np.allclose(seg.t, result.trajectory.t)
    np.testing.assert_allclose(seg.accel[:-1], result.trajectory.u[:, :3] / robot.mass)
    assert not np.any(seg.accel[-1]) and not np.any(seg.velocity[-1]) and not np.any(seg.omega[-1])
    fine = Segment.from_trajectory(result.trajectory, robot, min_rate_hz=4.0)
    assert np.max(np.diff(fine.t)) <= 0.25 + 1e-9 and len(fine) > len(seg)
    # the subdivided setpoints lie on the same motion: knots are kept, positions agree in between
    for k, tk in enumerate(result.trajectory.t):
        j = int(np.argmin(np.abs(fine.t - tk)))
        np.testing.assert_allclose(fine.position[j], result.trajectory.x[k, :3], atol=1e-9)
    p, _, _, _ = seg.sample_many(fine.t)
    assert np.max(np.linalg.norm(p - fine.position, axis=1)) < 1e-6
    with pytest.raises(ValueError):
        Segment.from_trajectory(result.trajectory, robot, min_rate_hz=0.0)


@pytest.mark.ros
def test_messages_round_trip():
    from planner_scp.ros import convert as rc

    seg = Segment(t=np.array([0.0, 0.5, 1.25]), position=np.random.default_rng(1).normal(size=(3, 3)),
                  orientation=np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)), velocity=np.ones((3, 3)),
                  omega=np.full((3, 3), 0.1), accel=np.full((3, 3), 0.01), alpha=np.full((3, 3), 0.02))
    back = rc.msg_to_segment(rc.segment_to_msg(seg, rc.ns_to_stamp(5_000_000_123)))
    for name in ("t", "position", "orientation", "velocity", "omega", "accel", "alpha"):
        np.testing.assert_allclose(getattr(back, name), getattr(seg, name), atol=1e-9, err_msg=name)
    req = rc.path_to_request(rc.make_path([(START.position, START.orientation), (GOAL.position, GOAL.orientation)],
                                          rc.ns_to_stamp(7_000_000_042), "world"))
    assert str(req.goal_id) == "7.000000042" and req.frame_id == "world" and req.poses[1].position == GOAL.position
    table = rc.ZoneTable()
    zones = table.apply(rc.zones_to_markers([Box.from_corners([0, 0, 0], [1, 2, 3])],
                                            [Box.from_corners([0.2, 0.2, 0.2], [0.4, 0.4, 0.4])], rc.ns_to_stamp(0)))
    assert len(zones.keep_in) == 1 and len(zones.keep_out) == 1
    np.testing.assert_allclose(zones.keep_in[0].hi, [1, 2, 3])
    zones = table.apply(rc.zones_to_markers([Box.from_corners([0, 0, 0], [1, 1, 1])], [], rc.ns_to_stamp(0)))
    assert len(zones.keep_out) == 0  # DELETEALL first: a new array replaces the old zones


@pytest.mark.ros
def test_fast_segment_serialization_matches_rclpy():
    from rclpy.serialization import deserialize_message, serialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from planner_scp.ros import convert as rc

    rng = np.random.default_rng(5)
    for k in (0, 1, 2, 7, 101):
        seg = Segment(np.sort(rng.uniform(0.0, 20.0, k)), *(rng.normal(size=(k, w)) for w in (3, 4, 3, 3, 3, 3)))
        for frame in ("", "w", "wo", "wor", "world", "world_frame_x"):  # every alignment of the points
            stamp = rc.ns_to_stamp(int(rng.integers(0, 2**40)))
            msg = rc.segment_to_msg(seg, stamp, frame)
            data = rc.segment_to_cdr(seg, stamp, frame)
            assert len(data) == len(serialize_message(msg))
            assert deserialize_message(data, MultiDOFJointTrajectory) == msg
            back, back_stamp, back_frame = rc.cdr_to_segment(serialize_message(msg))
            assert back_frame == frame and rc.stamp_to_ns(back_stamp) == rc.stamp_to_ns(stamp)
            ref = rc.msg_to_segment(msg)
            for name in ("t", "position", "orientation", "velocity", "omega", "accel", "alpha"):
                assert np.array_equal(getattr(back, name), getattr(ref, name)), name
    msg = rc.segment_to_msg(seg, rc.ns_to_stamp(1))
    for pt in msg.points:
        pt.velocities = []  # another producer may leave them out: zeros
    assert not rc.cdr_to_segment(serialize_message(msg))[0].velocity.any()
    msg.points[0].transforms = []
    with pytest.raises(ValueError, match="expected 1"):
        rc.cdr_to_segment(serialize_message(msg))
    with pytest.raises(ValueError, match="CDR"):
        rc.cdr_to_segment(b"\x00\x00\x00\x00")
