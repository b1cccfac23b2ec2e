"""The choreographer's failure outcomes, each through its public topics (mob/motion/goal in,
mob/motion/result and mob/state out), driven by a fake planner whose segments the test builds:

* REPLAN_FAILED: a tracking violation, replanning on, every replan refused by the planner;
* TOLERANCE_VIOLATION_POSITION_ENDPOINT: the segment ends where the robot cannot be;
* TOLERANCE_VIOLATION_ATTITUDE: an attitude step the controller lags behind;
* TOLERANCE_VIOLATION_VELOCITY / _OMEGA: Astrobee's flight modes disable both (tolerance 0, as
  flown); with a flight-mode table that enables them, a velocity / rate step violates them;
* INVALID_FLIGHT_MODE: an unknown flight mode is refused by the parameter service; a goal that
  finds no entry for the mode in the table gets INVALID_FLIGHT_MODE;
* CONTROL_FAILED: a choreographer without a controller (its own process, no simulator).

The planner's own budget (``max_time`` -> GustoConfig.time_limit_s) is in test/ros/test_planner_node.py
and test/scp/test_gusto.py.

Sim time drives every tracking check (tolerance_max_time is sim time), so none depends on the
machine's speed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from fakes import Answer, FakePlanner, hold, jump_then_hold, segment
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from ros_helpers import hard_timeout, make_collector, wait_for

from choreographer_sim.codes import MotionResponse, flight_modes
from choreographer_sim.ros.choreographer import ChoreographerNode
from choreographer_sim.ros.system import MotionClient, SimSystem, to_parameters
from planner_scp.core.quaternion import from_axis_angle, multiply
from planner_scp.ros import convert as rc
from planner_scp.ros.env import reserve_domain_id
from planner_scp.ros.interface import PlanResponse
from planner_scp.ros.qos import LATCHED_SUB
from planner_scp.ros.runtime import RosRuntime

pytestmark = pytest.mark.ros

START = (10.9, -7.0, 4.9)
GOAL = ((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))
FAST_SIM = {"real_time_factor": 10.0, "telemetry_rate_hz": 10.0}


def _system(lease, answer, **chor) -> tuple[SimSystem, FakePlanner, object]:
    system = SimSystem(domain_id=lease.domain_id, record=False, with_planner=False,
                       choreographer_params={"planner": "fake", **chor}, simulator_params=FAST_SIM)
    fake = system.runtime.add(FakePlanner(system.runtime.context, answer))
    states = system.runtime.add(make_collector(system.runtime.context,
                                               {"mob/state": (DiagnosticStatus, LATCHED_SUB)}, "state_collector"))
    system.wait_ready(planners=["fake"])
    return system, fake, states


def _states(col) -> list[str]:
    return [m.message for m in col.get("mob/state")]


def test_replan_failed_after_the_last_attempt():
    def answer(i, p0, q0):
        if i == 0:
            return jump_then_hold()(0, p0, q0)  # a violation: halt, replan
        return Answer(code=int(PlanResponse.NO_PATH_EXISTS), message="fake: no path")

    with hard_timeout(60), reserve_domain_id() as lease:
        system, fake, states = _system(lease, answer, tolerance_max_time=0.2, enable_replanning=True,
                                       max_replanning_attempts=2, replanning_wait=0.1)
        with system:
            code, message, values = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.REPLAN_FAILED, (message, values)
            assert message.startswith("replanning failed 2 times; last: planner 'fake' answered NO_PATH_EXISTS")
            assert "position tracking error" in values["last_violation"]
            assert values["replan_attempts"] == "2" and len(fake.goals) == 3  # the plan and two replans
            # mob/state is its own topic: the last state may reach the collector after the motion's result
            wait_for(lambda: _states(states)[-1:] == ["STOPPED"], 10, "the choreographer's state to end STOPPED")
            seen = _states(states)
            for state in ("CONTROLLING", "HALTING", "REPLANNING", "REPLAN_WAIT"):
                assert state in seen, (state, seen)


def test_endpoint_position_tolerance_violation():
    # holds 2 s, then the last two setpoints (at rest) 0.4 m away: nothing can follow in 0.5 s
    def answer(i, p0, q0):
        t = np.array([0.0, 1.0, 2.0, 2.5])
        pos = np.tile(p0, (4, 1))
        pos[2:, 0] += 0.4
        return Answer(segment=segment(t, pos, np.tile(q0, (4, 1))))

    with hard_timeout(60), reserve_domain_id() as lease:
        system, _fake, _ = _system(lease, answer, tolerance_max_time=30.0)  # no tracking violation first
        with system:
            code, message, values = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.TOLERANCE_VIOLATION_POSITION_ENDPOINT, (message, values)
            assert "endpoint position error" in message and "above 0.1 m" in message
            assert float(values["final_error_position"]) > 0.3


def test_attitude_tolerance_violation():
    def answer(i, p0, q0):
        seg = hold(p0, q0, 10.0)
        step = from_axis_angle([0.0, 0.0, 1.0], 1.0)  # 1 rad, the nominal tolerance is 0.3491 rad
        seg.orientation[seg.t >= 0.5] = multiply(q0, step)
        return Answer(segment=seg)

    with hard_timeout(60), reserve_domain_id() as lease:
        system, _fake, _ = _system(lease, answer, tolerance_max_time=0.2)
        with system:
            code, message, values = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.TOLERANCE_VIOLATION_ATTITUDE, (message, values)
            assert "attitude tracking error" in message and "'nominal' tolerance 0.3491 rad" in message


def test_velocity_and_rate_tolerances_are_off_as_flown_and_fire_where_a_mode_enables_them():
    for mode in flight_modes("iss").values():  # Astrobee's iss.config: tolerance_vel = tolerance_omega = 0
        assert mode.tolerance_vel == 0.0 and mode.tolerance_omega == 0.0, mode

    def answer(i, p0, q0):
        seg = hold(p0, q0, 5.0)
        moving = (seg.t >= 0.5) & (seg.t < 4.0)
        if i == 0:
            seg.velocity[moving, 0] = 0.15  # a reference velocity the held position contradicts
        else:
            seg.omega[moving, 2] = 0.15
        return Answer(segment=seg)

    with hard_timeout(60), reserve_domain_id() as lease:
        system, _fake, _ = _system(lease, answer, tolerance_max_time=0.2)
        with system:
            chor = system.choreographer
            nominal = chor._modes["nominal"]
            chor._modes = {**chor._modes, "nominal": dataclasses.replace(nominal, tolerance_vel=0.05,
                                                                          tolerance_omega=0.05)}
            code, message, _ = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.TOLERANCE_VIOLATION_VELOCITY, message
            assert "velocity tracking error" in message and "tolerance 0.05 m/s" in message
            code, message, _ = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.TOLERANCE_VIOLATION_OMEGA, message
            assert "omega tracking error" in message


def test_invalid_flight_mode():
    with hard_timeout(60), reserve_domain_id() as lease:
        system, fake, _ = _system(lease, lambda i, p0, q0: Answer(segment=hold(p0, q0, 2.0)))
        with system:
            chor = system.choreographer
            (res,) = chor.set_parameters([Parameter("flight_mode", value="warp")])
            assert not res.successful and "flight_mode must be one of off, nominal" in res.reason
            assert chor.get_parameter("flight_mode").value == "nominal"
            # the table has no entry for the mode the goal asks for (a mode table changed underneath)
            chor._modes = {k: v for k, v in chor._modes.items() if k != "nominal"}
            code, message, _ = system.move([GOAL], timeout_s=20)
            assert code == MotionResponse.INVALID_FLIGHT_MODE and "unknown flight mode 'nominal'" in message
            assert not fake.goals  # refused before planning


def test_control_failed_without_a_controller():
    """The choreographer as its own node, no simulator in the process: a planned segment cannot be flown."""
    with hard_timeout(60), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        fake = rt.add(FakePlanner(rt.context, lambda i, p0, q0: Answer(segment=hold(p0, q0, 2.0))))
        chor = rt.add(ChoreographerNode(None, context=rt.context,
                                        parameter_overrides=to_parameters({"planner": "fake"})))
        poser = rt.add(rclpy.create_node("pose_source", context=rt.context))
        pub = poser.create_publisher(PoseStamped, "loc/pose", 10)

        def publish_pose() -> None:
            msg = PoseStamped()
            msg.header.stamp = poser.get_clock().now().to_msg()
            msg.header.frame_id = "world"
            msg.pose = rc.pose_msg(START, (0.0, 0.0, 0.0, 1.0))
            pub.publish(msg)

        poser.create_timer(0.05, publish_pose)
        client = rt.add(MotionClient(context=rt.context))
        wait_for(lambda: chor.planner_ready("fake") and chor.current_pose() is not None and client.connected(),
                 20.0, "planner, pose and client")
        code, message, values = client.wait_result(client.send_move([GOAL]), 20.0)
        assert code == MotionResponse.CONTROL_FAILED and "no controller is connected" in message, message
        assert values["plan_response_name"] == "SUCCESS" and len(fake.goals) == 1
