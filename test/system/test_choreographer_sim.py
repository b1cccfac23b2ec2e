"""The one-process system over real rclpy: choreographer + planner_scp + trapezoidal + simulator + recorder.

Covers: a closed-loop MOVE reaches its goal within tolerance and its bag opens with rosbags and
holds the expected topics and counts; the plan deadline and the feedback watchdog fire as
PLAN_FAILED (no hang) and cancel the planner goal; a rejected parameter push fails the plan with
the planner's reason; validation rejects a trapezoidal segment through a keep-out (the robot does
not move) while the SCP planner plans around it; tracking-tolerance violations end the motion or,
with replanning, are recovered; motion-goal errors and a lost pose get their Motion codes, and a
replan after a halt waits pose_timeout for a fresh pose before it refuses.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import hard_timeout, wait_for
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from choreographer_sim.codes import MotionResponse, MotionState
from choreographer_sim.ros.system import SimSystem, to_parameters
from planner_scp.core.quaternion import angle_between
from planner_scp.core.segment import Segment
from planner_scp.ros import convert as rc
from planner_scp.ros.env import reserve_domain_id
from planner_scp.ros.interface import REGISTER_TOPIC, plan_topic
from planner_scp.ros.qos import LATCHED, RELIABLE

pytestmark = pytest.mark.ros

START = (10.9, -7.0, 4.9)
GOAL = ((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))
FAST_SIM = {"real_time_factor": 10.0, "telemetry_rate_hz": 10.0}


def test_closed_loop_move_reaches_goal_and_the_bag_holds_the_run(tmp_path: Path):
    with hard_timeout(120), reserve_domain_id() as lease:
        with SimSystem(domain_id=lease.domain_id, bag_root=tmp_path, run_id="move_test",
                       planner_params={"num_knots": 30}, simulator_params=FAST_SIM) as system:
            system.wait_ready()
            code, message, values = system.move([GOAL], timeout_s=60)
            assert code == MotionResponse.SUCCESS, (message, values)
            x = system.simulator.truth()
            assert np.linalg.norm(x[0:3] - np.asarray(GOAL[0])) < 0.02  # planner goal tolerance 0.01 + tracking
            assert float(angle_between(x[6:10], np.asarray(GOAL[1]))) < 0.02
            assert np.linalg.norm(x[3:6]) < 1e-3  # at rest
            assert float(values["final_error_position"]) < 0.1  # Astrobee's tolerance_pos_endpoint
            assert values["planner"] == "scp" and values["plan_response_name"] == "SUCCESS"
            assert "desired_vel=0.2" in values["pushed_parameters"] and "max_time=10.0" in values["pushed_parameters"]
            duration = float(values["segment_duration_s"])
            code2, message2, _ = system.move([GOAL], timeout_s=30)
            assert code2 == MotionResponse.ALREADY_THERE, message2
            bag = system.bag_path
        assert bag == tmp_path / "move_test"
    assert (bag / "move_test_0.mcap").is_file()

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["custom_data"]["complete"] == "true"
    store = get_typestore(Stores.ROS2_KILTED)
    for entry in meta["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        assert tm["type_description_hash"] == store.hash_rihs01(tm["type"]), tm["name"]
        assert tm["offered_qos_profiles"], tm["name"]

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/mob/motion/goal"] == 2 and counts["/mob/motion/result"] == 2
        for leaf in ("goal", "status", "result", "initial_guess"):
            assert counts[f"/mob/planner_scp/plan/{leaf}"] == 1, leaf
        assert counts["/mob/planner_scp/plan/feedback"] >= 1
        assert counts["/mob/planner/register"] >= 2  # scp and trapezoidal (latched)
        assert counts["/mob/state"] >= 3  # (IDLE,) PLANNING, CONTROLLING, STOPPED
        assert counts["/mob/choreographer/segment"] == 1 and counts["/gnc/ctl/segment"] == 1
        assert counts["/mob/mapper/zones"] == 1
        for topic in ("/loc/pose", "/loc/truth/pose", "/loc/twist", "/gnc/ekf", "/gnc/ctl/command"):
            assert counts[topic] >= 10 * duration, (topic, counts[topic])  # 10 Hz of sim time, the whole flight
        assert counts["/rosout"] >= 3 and counts["/parameter_events"] >= 5 and counts["/clock"] > 0
        results, pushed, states, pose_stamps = [], set(), [], []
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/loc/truth/pose":
                pose_stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            elif conn.topic == "/mob/motion/result":
                results.append({kv.key: kv.value for kv in msg.values})
            elif conn.topic == "/parameter_events" and msg.node == "/planner_scp":
                pushed |= {p.name for p in msg.changed_parameters}
            elif conn.topic == "/mob/state":
                states.append(msg.message)
        assert [r["response_name"] for r in results] == ["SUCCESS", "ALREADY_THERE"]
        assert {"desired_vel", "desired_accel", "desired_omega", "desired_alpha", "max_time"} <= pushed
        # the latched IDLE from before the run reaches a late-joining recorder only if PLANNING does not
        # replace it in the depth-1 history first; the states of the run itself are all there
        assert [x for x in states if x != "IDLE"][:3] == ["PLANNING", "CONTROLLING", "STOPPED"]
        gaps = np.diff(np.sort(pose_stamps))
        assert np.all(gaps < 0.15), float(np.max(gaps))  # no telemetry sample lost (10 Hz of sim time)


def test_plan_deadline_fires_as_plan_failed_not_a_hang():
    with hard_timeout(90), reserve_domain_id() as lease:
        chor = {"timeout_plan_deadline": 0.3, "plan_num_knots": 300}
        with SimSystem(domain_id=lease.domain_id, record=False, choreographer_params=chor,
                       simulator_params=FAST_SIM) as system:
            system.wait_ready()
            t0 = time.monotonic()
            code, message, _ = system.move([((11.4, -6.0, 5.2), (0.0, 0.0, 0.0, 1.0))], timeout_s=20)
            elapsed = time.monotonic() - t0
            assert code == MotionResponse.PLAN_FAILED, message
            assert "plan deadline of 0.3 s exceeded" in message
            assert elapsed < 5.0
            wait_for(lambda: not system.planner.busy, 20.0, "the planner to drop the cancelled goal")
            # the dynamic parameters were pushed to the planner before the plan
            assert system.planner.get_parameter("num_knots").value == 300
            assert system.planner.get_parameter("max_time").value == 0.3
            # the choreographer is back in a waiting state and plans again once the deadline allows it
            results = system.choreographer.set_parameters(
                to_parameters({"timeout_plan_deadline": 10.0, "plan_num_knots": 30}, {"timeout_plan_deadline": "double"}))
            assert all(r.successful for r in results)
            code2, message2, _ = system.move([GOAL], timeout_s=60)
            assert code2 == MotionResponse.SUCCESS, message2


def test_validation_rejects_a_segment_through_a_keep_out_and_scp_avoids_it():
    goal = ((10.9, -5.8, 4.9), (0.0, 0.0, 0.0, 1.0))
    box = [10.75, -6.5, 4.75, 11.05, -6.3, 5.05]  # straight across the line from START to goal
    chor = {"planner": "trapezoidal", "keepout_boxes": box}
    sim = {"real_time_factor": 20.0, "telemetry_rate_hz": 5.0}
    with (hard_timeout(120), reserve_domain_id() as lease,
          SimSystem(domain_id=lease.domain_id, record=False, planner_params={"num_knots": 30},
                    choreographer_params=chor, simulator_params=sim) as system):
            system.wait_ready()
            wait_for(lambda: len(system.planner.zones.obstacles) == 1, 5.0, "the planner to receive the zones")
            code, message, values = system.move([goal], timeout_s=30)
            assert code == MotionResponse.VIOLATES_KEEP_OUT, message
            assert "keep-out zone 'keepout_0' violated" in message and values["planner"] == "trapezoidal"
            assert np.linalg.norm(system.simulator.truth()[0:3] - np.asarray(START)) < 1e-3  # never moved
            assert system.choreographer.set_parameters([Parameter("planner", value="scp")])[0].successful
            code2, message2, values2 = system.move([goal], timeout_s=90)
            assert code2 == MotionResponse.SUCCESS, (message2, values2)
            assert values2["planner"] == "scp" and values2["plan_keep_out_zones"] == "1"
            assert "segment valid" in values2["validation"]
            assert np.linalg.norm(system.simulator.truth()[0:3] - np.asarray(goal[0])) < 0.03


def test_motion_goal_errors_get_their_codes():
    with (hard_timeout(90), reserve_domain_id() as lease,
          SimSystem(domain_id=lease.domain_id, record=False, planner_params={"num_knots": 30},
                    simulator_params=FAST_SIM) as system):
            system.wait_ready()
            c = system.client
            assert c.wait_result(c.send_move([]), 10)[0] == MotionResponse.UNEXPECTED_EMPTY_STATES
            code, message, _ = c.wait_result(c.send_move([GOAL], frame_id="body"), 10)
            assert code == MotionResponse.INVALID_REFERENCE_FRAME and "'body'" in message
            code, message, _ = c.wait_result(c.send_move([((np.nan, -6.8, 5.0), (0.0, 0.0, 0.0, 1.0))]), 20)
            assert code == MotionResponse.PLAN_FAILED and "BAD_ARGUMENTS" in message and "not finite" in message
            code, message, _ = c.wait_result(c.send_move([((11.2, -6.8, 5.0), (0.0, 0.0, 0.7, 0.7))]), 20)
            assert code == MotionResponse.PLAN_FAILED and "unit quaternion" in message
            # a second goal while the first one flies is refused; then cancel the first one
            first = c.send_move([GOAL])
            wait_for(lambda: system.choreographer.state.name == "CONTROLLING", 30, "the first goal to fly")
            code, message, _ = c.wait_result(c.send_move([GOAL]), 10)
            assert code == MotionResponse.NOT_IN_WAITING_MODE and "CONTROLLING" in message
            c.cancel(first)
            assert c.wait_result(first, 10)[0] == MotionResponse.CANCELLED
            assert system.choreographer.state.name == "STOPPED"


class FakePlanner(Node):
    """Planner ``fake`` on the standard planner topics, for failure modes the real planners never show.

    ``mode``: ``silent`` (never answers), ``jump`` (first answer: a segment whose setpoints jump
    0.6 m, which the controller cannot track; later answers: hold the start pose).
    ``reject``: a parameter name whose every set is refused.
    """

    def __init__(self, context, mode: str = "silent", reject: str = "") -> None:
        super().__init__("planner_fake", context=context)
        for name, default in (("desired_vel", 0.2), ("desired_accel", 0.0175), ("desired_omega", 0.1745),
                              ("desired_alpha", 0.1745), ("desired_rate", 1.0), ("faceforward", False),
                              ("max_time", 10.0)):
            self.declare_parameter(name, default)
        self.mode, self.reject = mode, reject
        self.goals: list = []
        self.cancels: list = []
        self.add_on_set_parameters_callback(self._on_set)
        self._status = self.create_publisher(DiagnosticStatus, plan_topic("fake", "status"), RELIABLE)
        self._result = self.create_publisher(MultiDOFJointTrajectory, plan_topic("fake", "result"), RELIABLE)
        self.create_subscription(PathMsg, plan_topic("fake", "goal"), self._on_goal, RELIABLE)
        self.create_subscription(Header, plan_topic("fake", "cancel"), self.cancels.append, RELIABLE)
        self._register = self.create_publisher(KeyValue, REGISTER_TOPIC, LATCHED)
        self._register.publish(KeyValue(key="fake", value="fake planner for tests"))

    def _on_set(self, params):
        bad = [p.name for p in params if p.name == self.reject]
        if bad:
            return SetParametersResult(successful=False, reason=f"fake planner refuses {bad[0]}")
        return SetParametersResult(successful=True)

    def _on_goal(self, msg) -> None:
        self.goals.append(msg)
        if self.mode == "silent":
            return
        p0, q0 = rc.pose_arrays(msg.poses[0].pose)
        t = np.arange(0.0, 10.01, 0.5)
        pos = np.tile(p0, (t.size, 1))
        if len(self.goals) == 1:
            pos[1:, 0] += 0.6  # a step the controller lags behind for seconds
        zeros = np.zeros((t.size, 3))
        seg = Segment(t, pos, np.tile(q0, (t.size, 1)), zeros, zeros.copy(), zeros.copy(), zeros.copy())
        self._result.publish(rc.segment_to_msg(seg, msg.header.stamp))
        values = {"goal_id": str(rc.goal_id_of(msg.header.stamp)), "response": 1, "response_name": "SUCCESS"}
        self._status.publish(rc.make_status("fake", 0, "fake segment", values))


def _fake_system(lease, fake_mode: str, reject: str = "", **chor):
    system = SimSystem(domain_id=lease.domain_id, record=False, with_planner=False,
                       choreographer_params={"planner": "fake", **chor}, simulator_params=FAST_SIM)
    fake = system.runtime.add(FakePlanner(system.runtime.context, fake_mode, reject))
    system.wait_ready(planners=["fake"])
    return system, fake


def test_feedback_watchdog_fires_and_cancels_the_planner_goal():
    with hard_timeout(60), reserve_domain_id() as lease:
        system, fake = _fake_system(lease, "silent", timeout_plan_response=0.5)
        with system:
            t0 = time.monotonic()
            code, message, _ = system.move([GOAL], timeout_s=20)
            assert code == MotionResponse.PLAN_FAILED and "(watchdog)" in message, message
            assert 0.4 < time.monotonic() - t0 < 3.0
            wait_for(lambda: fake.cancels, 5.0, "the cancel of the planner goal")
            assert fake.cancels[0].stamp == fake.goals[0].header.stamp


def test_a_rejected_parameter_push_is_a_plan_failure_with_the_reason():
    with hard_timeout(60), reserve_domain_id() as lease:
        system, fake = _fake_system(lease, "silent", reject="desired_accel")
        with system:
            code, message, _ = system.move([GOAL], timeout_s=20)
            assert code == MotionResponse.PLAN_FAILED, message
            assert "planner 'fake' rejected desired_accel = 0.0175: fake planner refuses desired_accel" in message
            assert not fake.goals  # no request is sent to a planner that refused its parameters


def test_tracking_violation_without_and_with_replanning():
    with hard_timeout(90), reserve_domain_id() as lease:
        system, fake = _fake_system(lease, "jump", tolerance_max_time=0.2)
        with system:
            code, message, _ = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.TOLERANCE_VIOLATION_POSITION, message
            assert "position tracking error" in message
            fake.goals.clear()
            assert all(r.successful for r in system.choreographer.set_parameters(
                [Parameter("enable_replanning", value=True), Parameter("replanning_wait", value=0.1)]))
            code, message, values = system.move([GOAL], timeout_s=30)
            assert code == MotionResponse.SUCCESS, (message, values)
            assert values["replan_attempts"] == "1" and "position tracking error" in values["last_violation"]
            assert len(fake.goals) == 2  # the plan and the replan from where the robot halted


def test_a_replan_without_a_pose_waits_pose_timeout_for_one():
    """HALTING after a tracking violation, replanning on: the replan starts from a fresh loc/pose.
    Localization lost during the halt: CANNOT_QUERY_ROBOT_POSE, no earlier than replanning_wait +
    pose_timeout after the halt, and no replan sent; localization back within that window: the replan
    flies."""
    timeout, wait = 2.0, 3.0  # the pose goes stale (2 s) inside the halt's wait (3 s, the largest allowed)
    lost = [9.9, -8.0, 3.9, 12.2, -5.8, 6.0]  # 1 m around the start: dead reckoning stays inside
    with hard_timeout(120), reserve_domain_id() as lease:
        system, fake = _fake_system(lease, "jump", tolerance_max_time=0.2, enable_replanning=True,
                                    replanning_wait=wait, pose_timeout=timeout)
        with system:
            sim, chor, c = system.simulator, system.choreographer, system.client
            for comes_back in (False, True):
                fake.goals.clear()  # the fake's first answer jumps: a violation, then the halt
                wait_for(lambda: chor.current_pose() is not None, 10.0, "a fresh loc/pose")
                goal = c.send_move([GOAL])
                wait_for(lambda: chor.state is MotionState.HALTING, 20.0, "the halt after the violation")
                t_halt = time.monotonic()
                assert sim.set_parameters(to_parameters({"lost_regions": lost}))[0].successful
                wait_for(lambda: chor.current_pose() is None, wait, "loc/pose to go stale during the halt")
                if comes_back:
                    time.sleep(max(0.0, wait + 0.5 - (time.monotonic() - t_halt)))
                    assert chor.state is MotionState.HALTING  # past its wait, the replan waits for a pose
                    assert len(fake.goals) == 1
                    assert sim.set_parameters(to_parameters({"lost_regions": []}))[0].successful
                code, message, values = c.wait_result(goal, 30)
                if comes_back:
                    assert code == MotionResponse.SUCCESS, (message, values)
                    assert values["replan_attempts"] == "1" and len(fake.goals) == 2
                else:
                    assert code == MotionResponse.CANNOT_QUERY_ROBOT_POSE, message
                    assert "no robot pose to replan from" in message
                    assert time.monotonic() - t_halt >= wait + timeout - 0.5
                    assert len(fake.goals) == 1  # no replan was sent
                    assert sim.set_parameters(to_parameters({"lost_regions": []}))[0].successful


def test_lost_localization_means_no_pose():
    # 3 s: far above what the suite's load can stall loc/pose by. Lost, the estimate dead-reckons away at
    # 0.01 m/s and the robot holding it drifts with it: at 2x real time it stays 25 s in the 0.5 m margin.
    timeout = 3.0
    chor_params = {"planner": "trapezoidal", "pose_timeout": timeout}
    with (hard_timeout(90), reserve_domain_id() as lease,
          SimSystem(domain_id=lease.domain_id, record=False, with_planner=False, choreographer_params=chor_params,
                    simulator_params={"real_time_factor": 2.0, "telemetry_rate_hz": 10.0}) as system):
        system.wait_ready(planners=["trapezoidal"], topics=())
        sim, chor, c = system.simulator, system.choreographer, system.client
        (bad,) = sim.set_parameters(to_parameters({"lost_regions": [1.0, 2.0, 3.0]}))
        assert not bad.successful and "multiple of 6" in bad.reason
        lost = [10.4, -7.5, 4.4, 11.4, -6.5, 5.4]  # around the start pose: fault injected at run time
        assert sim.set_parameters(to_parameters({"lost_regions": lost}))[0].successful
        wait_for(lambda: chor.current_pose() is None, 10.0, "loc/pose to stop")
        t0 = time.monotonic()
        code, message, _ = system.move([GOAL], timeout_s=20)
        assert code == MotionResponse.CANNOT_QUERY_ROBOT_POSE and "no robot pose" in message
        assert time.monotonic() - t0 >= timeout  # it waited for a pose before refusing
        # a goal waiting for its pose: a second goal is refused, a cancel ends it
        waiting = c.send_move([GOAL])
        wait_for(lambda: chor.busy, 10.0, "the goal to wait for a pose")
        code, message, _ = c.wait_result(c.send_move([GOAL]), 10)
        assert code == MotionResponse.NOT_IN_WAITING_MODE and "waiting for a robot pose" in message
        c.cancel(waiting)
        assert c.wait_result(waiting, 10)[0] == MotionResponse.CANCELLED
        # localization comes back while a goal waits: the goal flies
        waiting = c.send_move([GOAL])
        wait_for(lambda: chor.busy, 10.0, "the goal to wait for a pose")
        assert sim.set_parameters(to_parameters({"lost_regions": []}))[0].successful
        code, message, _ = c.wait_result(waiting, 30)
        assert code == MotionResponse.SUCCESS, message
