"""Problem files and validation: every bad input is a ProblemError naming its field."""

import json
import math

import numpy as np
import pytest

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import default_horizon
from planner_scp.files.problem_file import load_problem, problem_from_dict

GOOD = {
    "environment": "iss",
    "start": {"position": [10.9, -8.0, 4.8], "orientation": [0, 0, 0, 1]},
    "goal": {"position": [11.2, -6.8, 5.0], "orientation": [0, 0, 0, 1]},
    "obstacles": [{"min": [11.5, -5.0, 4.0], "max": [11.8, -4.5, 4.4]}],
    "num_knots": 40,
}


def _with(path, value):
    data = json.loads(json.dumps(GOOD))
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    if value is KeyError:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


def test_good_problem_loads_with_documented_defaults():
    pb = problem_from_dict(GOOD)
    assert pb.num_knots == 40 and pb.environment.name == "iss"
    assert pb.robot.mass == pytest.approx(9.583788668)
    assert pb.limits.v_max == pytest.approx(0.2) and pb.limits.w_max == pytest.approx(0.1745)
    assert pb.limits.f_max == pytest.approx(9.583788668 * 0.0175)
    assert pb.limits.m_max == pytest.approx(0.14271405 * 0.1745)
    assert pb.horizon_s == default_horizon(pb.start, pb.goal, pb.limits, pb.robot, pb.obstacles, pb.safe_distance)
    assert len(pb.obstacles) == 1


@pytest.mark.parametrize("path,value,field", [
    ("start.position", [float("nan"), 0, 0], "start.position"),
    ("goal.position", [11.0, -7.0, math.inf], "goal.position"),
    ("goal.orientation", [0, 0, 0, 2.0], "goal.orientation"),
    ("start.orientation", [0, 0, 0, 0], "start.orientation"),
    ("goal.position", [20.0, -7.0, 5.0], "goal.position"),  # outside the keep-in zone
    ("goal.position", [11.65, -4.75, 4.2], "goal.position"),  # inside the obstacle
    ("start.position", [1, 2], "start.position"),
    ("obstacles.0.max", [11.5, -5.0, 4.0], "obstacles[0]"),  # zero-size box
    ("num_knots", 1, "num_knots"),
    ("num_knots", 10**6, "num_knots"),
    ("num_knots", 12.5, "num_knots"),
    ("horizon_s", -3.0, "horizon_s"),
    ("limits", {"v_max": 0.0}, "limits.v_max"),
    ("limits", {"speed": 1.0}, "limits.speed"),
    ("environment", "mars", "environment"),
    ("colour", "red", "colour"),
    ("goal.velocity", [0.1, 0, 0], "goal.velocity"),
    ("goal", KeyError, "goal"),
    ("solver", {"max_iterationz": 3}, "solver.max_iterationz"),
    ("solver", {"max_iterations": "many"}, "solver.max_iterations"),
    ("solver", {"rho_1": 2.0}, "solver.rho_1"),
])
def test_bad_input_names_the_field(path, value, field):
    with pytest.raises(ProblemError) as err:
        problem_from_dict(_with(path, value))
    assert err.value.field == field
    assert str(err.value).startswith(field + ":")


def test_planar_environment_rejects_3d_states():
    data = {"environment": "granite", "start": {"position": [0.5, 0.5, -0.675], "orientation": [0, 0, 0, 1]},
            "goal": {"position": [-0.5, 0.2, -0.3], "orientation": [0, 0, 0, 1]}}
    with pytest.raises(ProblemError, match="goal.position"):
        problem_from_dict(data)
    data["goal"] = {"position": [-0.5, 0.2, -0.675], "orientation": [0.7071068, 0, 0, 0.7071068]}
    with pytest.raises(ProblemError, match="only yaw"):
        problem_from_dict(data)


def test_malformed_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("start: [1, 2\n")
    with pytest.raises(ProblemError, match="not valid YAML") as err:
        load_problem(bad)
    assert err.value.field == "problem"
    with pytest.raises(ProblemError, match="cannot read"):
        load_problem(tmp_path / "missing.yaml")
    listy = tmp_path / "list.json"
    listy.write_text("[1, 2]")
    with pytest.raises(ProblemError, match="mapping"):
        load_problem(listy)
    # YAML keys need not be strings: a null, numeric or mixed key set must not reach the key checks
    for text, field in (("?\n", "problem"), ("start: {1: 2, position: [0, 0, 0]}\n", "problem.start"),
                        ("obstacles: [{2: 3}]\n", "problem.obstacles[0]")):
        bad.write_text(text)
        with pytest.raises(ProblemError, match="is not a string") as err:
            load_problem(bad)
        assert err.value.field == field


def test_exponent_floats_without_a_dot_are_numbers(tmp_path):
    """YAML 1.2 reads 1e-2 as a float; PyYAML's YAML 1.1 resolver alone would make it a string."""
    path = tmp_path / "p.yaml"
    path.write_text("environment: iss\nstart: {position: [10.9, -8.0, 4.8], orientation: [0, 0, 0, 1]}\n"
                    "goal: {position: [11.2, -6.6, 5.0], orientation: [0, 0, 0, 1]}\n"
                    "goal_tolerance: {position: 2e-2, attitude: 5E-2}\nsolver: {osqp_eps_abs: 1e-3}\n")
    pb = load_problem(path)
    assert pb.goal_position_tolerance == 0.02 and pb.goal_attitude_tolerance == 0.05
    assert pb.solver_overrides["osqp_eps_abs"] == 0.001
    path.write_text(path.read_text().replace("2e-2", "2e-2x"))  # still a string: a clear error, not a number
    with pytest.raises(ProblemError, match="goal_tolerance.position"):
        load_problem(path)


def test_round_trip_through_dict(tmp_path):
    pb = problem_from_dict(GOOD)
    again = problem_from_dict(pb.to_dict())
    assert again.horizon_s == pb.horizon_s and again.num_knots == pb.num_knots
    assert np.allclose(again.goal.position, pb.goal.position)
    assert np.allclose(again.obstacles[0].lo, pb.obstacles[0].lo)


def test_horizon_rule_grows_with_distance_rotation_and_obstacles():
    near = problem_from_dict(_with("goal.position", [11.0, -7.8, 4.8]))
    far = problem_from_dict(_with("goal.position", [11.0, -4.0, 4.8]))
    assert far.horizon_s > near.horizon_s >= 5.0
    rot = problem_from_dict(_with("goal.orientation", [0, 0, 1, 0]))
    base = problem_from_dict(GOOD)
    assert rot.horizon_s >= base.horizon_s
    blocked = _with("obstacles", [{"min": [10.8, -7.5, 4.6], "max": [11.3, -7.2, 5.2]}])
    assert problem_from_dict(blocked).horizon_s > base.horizon_s
