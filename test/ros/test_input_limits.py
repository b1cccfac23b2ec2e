"""Input limits (issue 7, README 'Input limits'): each documented limit is enforced with a clear error.

* N: MIN_KNOTS..MAX_KNOTS (4..2000) in problem files, the node's ``num_knots`` parameter (a set
  outside is rejected with the reason) and N = ceil(T / time_step_s) from a time step (the goal is
  answered BAD_ARGUMENTS naming ``time_step_s``);
* keep-out boxes: MAX_OBSTACLES (64) in problem files and in the zones the node received;
* poses per goal: any number >= 2, intermediate ones ignored (tested with 1000 in test_fuzz_node).
"""

from __future__ import annotations

import pytest
from ros_helpers import FAR_GOAL, START, hard_timeout

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import MAX_KNOTS, MAX_OBSTACLES, MIN_KNOTS, Box
from planner_scp.files.problem_file import problem_from_dict
from planner_scp.ros.env import reserve_domain_id
from planner_scp.ros.interface import GoalId
from planner_scp.ros.params import PlannerSettings, validate_parameter
from planner_scp.ros.requests import PlanRequest, PoseIn, Zones, build_problem
from planner_scp.ros.runtime import RosRuntime

BASE = {"environment": "iss", "start": {"position": [10.9, -7.0, 4.9], "orientation": [0, 0, 0, 1]},
        "goal": {"position": [11.2, -6.8, 5.0], "orientation": [0, 0, 0, 1]}}


def _boxes(n: int) -> list[dict]:
    return [{"min": [10.0 + 0.01 * i, -10.0, 4.0], "max": [10.005 + 0.01 * i, -9.995, 4.005]} for i in range(n)]


def test_documented_values():
    assert (MIN_KNOTS, MAX_KNOTS, MAX_OBSTACLES) == (4, 2000, 64)


@pytest.mark.ros
def test_documented_queue_depth():
    from planner_scp.ros.qos import RELIABLE

    assert RELIABLE.depth == 100


def test_problem_file_limits_named():
    assert problem_from_dict({**BASE, "num_knots": MAX_KNOTS}).num_knots == MAX_KNOTS
    for n in (MIN_KNOTS - 1, MAX_KNOTS + 1):
        with pytest.raises(ProblemError, match=r"num_knots.*\[4, 2000\]"):
            problem_from_dict({**BASE, "num_knots": n})
    assert len(problem_from_dict({**BASE, "obstacles": _boxes(MAX_OBSTACLES)}).obstacles) == MAX_OBSTACLES
    with pytest.raises(ProblemError, match="at most 64 keep-out boxes"):
        problem_from_dict({**BASE, "obstacles": _boxes(MAX_OBSTACLES + 1)})
    with pytest.raises(ProblemError) as exc:
        problem_from_dict({**BASE, "time_step_s": 0.001})  # N = ceil(T / dt) > 2000
    assert exc.value.field in ("num_knots", "time_step_s"), exc.value


def test_node_limits_enforced():
    assert validate_parameter("num_knots", MAX_KNOTS) is None
    assert "num_knots" in (validate_parameter("num_knots", MAX_KNOTS + 1) or "")
    settings = PlannerSettings.from_parameters({"num_knots": 20})
    zones = Zones(obstacles=tuple(Box.from_corners(b["min"], b["max"], f"k{i}")
                                  for i, b in enumerate(_boxes(MAX_OBSTACLES + 1))))
    req = PlanRequest(GoalId(1, 0), "world", (PoseIn(*START), PoseIn(*FAR_GOAL)))
    with pytest.raises(ProblemError, match="65 keep-out zones around the move; at most 64"):
        build_problem(req, settings, zones)


@pytest.mark.ros
def test_node_answers_beyond_the_limits_with_the_reason():
    from test_planner_node import Harness

    with hard_timeout(60), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=20)
        res = h.set_parameters(num_knots=MAX_KNOTS + 1)
        assert not res[0].successful and "num_knots" in res[0].reason
        assert [r.successful for r in h.set_parameters(num_knots=0, time_step_s=0.001)] == [True, True]
        st = h.status(h.send([START, FAR_GOAL]), timeout_s=20)
        assert st["response_name"] == "BAD_ARGUMENTS" and "time_step_s" in st["_message"], st
        assert [r.successful for r in h.set_parameters(num_knots=20)] == [True]
        assert h.status(h.send([START, FAR_GOAL]), timeout_s=30)["response"] == "1"  # and it plans again
