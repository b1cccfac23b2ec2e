"""The choreographer joins a planner's status and segment by the documented rule (docs/ros_interface.md,
"Joining a goal's status and its segment"), through its public topics, against a fake planner that
sends them in the order DDS may deliver them and worse:

* the status first, the segment withheld until the test has seen the choreographer hold the status:
  the motion waits in PLANNING, then flies the segment;
* a status whose ``segment_points`` disagrees with the segment: PLAN_FAILED naming both counts;
* a status naming a segment that never comes: the watchdog says so;
* ALREADY_THERE without ``segment_points``: done at once, nothing flown.
"""

from __future__ import annotations

import threading

import pytest
from fakes import Answer, FakePlanner, hold
from ros_helpers import hard_timeout, wait_for

from choreographer_sim.codes import MotionResponse, MotionState
from choreographer_sim.ros.system import SimSystem
from planner_scp.ros.env import reserve_domain_id
from planner_scp.ros.interface import PlanResponse

pytestmark = pytest.mark.ros

GOAL = ((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))
FAST_SIM = {"real_time_factor": 10.0, "telemetry_rate_hz": 10.0}


def _system(lease, answer, **chor):
    system = SimSystem(domain_id=lease.domain_id, record=False, with_planner=False,
                       choreographer_params={"planner": "fake", **chor}, simulator_params=FAST_SIM)
    fake = system.runtime.add(FakePlanner(system.runtime.context, answer))
    system.wait_ready(planners=["fake"])
    return system, fake


def test_a_status_before_its_segment_waits_for_it_and_flies_it():
    release = threading.Event()
    with hard_timeout(60), reserve_domain_id() as lease:
        system, _fake = _system(lease, lambda i, p0, q0: Answer(segment=hold(p0, q0, 3.0), segment_gate=release))
        with system:
            chor = system.choreographer
            goal = system.client.send_move([GOAL])
            wait_for(lambda: chor._motion is not None and chor._motion.plan_status is not None, 20.0,
                     "the choreographer to hold the status")
            assert chor.state is MotionState.PLANNING and chor._motion.plan_segment is None
            release.set()
            code, message, values = system.client.wait_result(goal, 30.0)
            assert code == MotionResponse.SUCCESS, (message, values)
            assert values["segment_points"] == "7" and values["plan_response_name"] == "SUCCESS"


def test_a_segment_that_disagrees_with_its_status_is_a_plan_failure():
    with hard_timeout(60), reserve_domain_id() as lease:
        system, _ = _system(lease, lambda i, p0, q0: Answer(segment=hold(p0, q0, 3.0), segment_points=5))
        with system:
            code, message, _ = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.PLAN_FAILED, message
            assert "published a segment of 7 points" in message and "its status names 5" in message


def test_a_status_whose_segment_never_comes_fails_by_the_watchdog():
    with hard_timeout(60), reserve_domain_id() as lease:
        system, fake = _system(lease, lambda i, p0, q0: Answer(segment=hold(p0, q0, 3.0), send_segment=False),
                               timeout_plan_response=1.0, timeout_plan_deadline=60.0)
        with system:
            code, message, _ = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.PLAN_FAILED, message
            assert "a status but no segment from planner 'fake'" in message and "(watchdog)" in message
            wait_for(lambda: fake.cancels, 5.0, "the cancel of the planner goal")


def test_already_there_without_a_segment_ends_at_once():
    with hard_timeout(60), reserve_domain_id() as lease:
        system, _ = _system(lease, lambda i, p0, q0: Answer(code=int(PlanResponse.ALREADY_THERE), message="there"))
        with system:
            code, message, values = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.ALREADY_THERE, (message, values)
            assert "segment_points" not in values and system.choreographer.state is MotionState.STOPPED
