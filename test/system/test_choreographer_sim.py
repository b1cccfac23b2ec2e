"""The one-process system over real rclpy: choreographer + planner_scp + trapezoidal + simulator + recorder.

Covers: a closed-loop MOVE reaches its goal within tolerance and its bag opens with rosbags and
holds the expected topics and counts; the plan deadline and the feedback watchdog fire as
PLAN_FAILED (no hang) and cancel the planner goal; a rejected parameter push fails the plan with
the planner's reason; validation rejects a trapezoidal segment through a keep-out (the robot does
not move) while the SCP planner plans around it; tracking-tolerance violations end the motion or,
with replanning, are recovered; motion-goal errors and a lost pose get their Motion codes, and a
replan after a halt waits pose_timeout for a fresh pose before it refuses; a move right after another
plans from a pose taken after that flight.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from fakes import Answer, FakePlanner, PlanGate, hold, jump_then_hold
from rclpy.parameter import Parameter
from ros_helpers import hard_timeout, wait_for
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from choreographer_sim.codes import MotionResponse, MotionState
from choreographer_sim.ros.system import SimSystem, to_parameters
from planner_scp.core.quaternion import angle_between
from planner_scp.ros.env import reserve_domain_id

pytestmark = pytest.mark.ros

START = (10.9, -7.0, 4.9)
GOAL = ((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))
FAST_SIM = {"real_time_factor": 10.0, "telemetry_rate_hz": 10.0}


#: the bag test's telemetry: 2 Hz of sim time at 5x real time = 10 messages/s per topic, so the
#: publishers' 200-deep histories hold 20 s of wall time for a recorder that falls behind (load, GIL)
TELEMETRY_HZ = 2.0
BAG_SIM = {"real_time_factor": 5.0, "telemetry_rate_hz": TELEMETRY_HZ}


def test_a_move_right_after_another_plans_from_a_pose_taken_after_that_flight():
    """At a low telemetry rate the latest loc/pose when a motion ends was taken before the robot reached its
    goal (during the flight, or before it set off). The choreographer plans the next motion only from a pose stamped after the last flight
    ended, so the next segment starts where the robot is: its tracking error stays at the controller's,
    not the distance flown since that stale pose."""
    # a pose every 50 s of sim time, longer than a flight: when a motion ends, the latest pose is one taken
    # before or during it, whatever the phase
    sparse = {"real_time_factor": 10.0, "telemetry_rate_hz": 0.02}
    there, back = GOAL, (START, (0.0, 0.0, 0.0, 1.0))
    with hard_timeout(120), reserve_domain_id() as lease, SimSystem(
            domain_id=lease.domain_id, record=False, with_planner=False, simulator_params=sparse,
            choreographer_params={"planner": "trapezoidal", "pose_timeout": 20.0}) as system:  # poses 5 s apart
        system.wait_ready(planners=["trapezoidal"])
        for goal in (there, back, there):
            code, message, values = system.move([goal], timeout_s=60)  # each sent as soon as the last ended
            assert code == MotionResponse.SUCCESS, (message, values)
            assert float(values["max_error_position"]) < 0.005, values
        assert np.linalg.norm(system.simulator.truth()[0:3] - np.asarray(there[0])) < 0.02


def test_closed_loop_move_reaches_goal_and_the_bag_holds_the_run(tmp_path: Path):
    with hard_timeout(120), reserve_domain_id() as lease:
        with SimSystem(domain_id=lease.domain_id, bag_root=tmp_path, run_id="move_test",
                       planner_params={"num_knots": 30}, simulator_params=BAG_SIM) as system:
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
            assert counts[topic] >= TELEMETRY_HZ * duration, (topic, counts[topic])  # sim time, the whole flight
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
        gaps = np.diff(np.sort(pose_stamps))  # sim time: the stamps do not depend on the machine's speed
        assert np.all(gaps < 1 / TELEMETRY_HZ + 0.02), float(np.max(gaps))  # no sample lost (one 16 ms step slack)


def test_plan_deadline_fires_as_plan_failed_not_a_hang(monkeypatch):
    """The real planner node, whose plan to the far goal cannot finish (PlanGate: it waits until the node
    stops it): the choreographer's deadline must fire, cancel the planner goal and stop the plan."""
    far = ((11.4, -6.0, 5.2), (0.0, 0.0, 0.0, 1.0))
    gate = PlanGate(monkeypatch, block=lambda problem: np.allclose(problem.goal.position, far[0]))
    deadline = 1.0
    with hard_timeout(90), reserve_domain_id() as lease:
        chor = {"timeout_plan_deadline": deadline, "plan_num_knots": 300}
        with SimSystem(domain_id=lease.domain_id, record=False, choreographer_params=chor,
                       simulator_params=FAST_SIM) as system:
            system.wait_ready()
            t0 = time.monotonic()
            goal = system.client.send_move([far])
            assert gate.entered.wait(20.0), "the plan did not start"
            entered = time.monotonic()
            code, message, _ = system.client.wait_result(goal, timeout_s=30)
            answered = time.monotonic()
            assert code == MotionResponse.PLAN_FAILED, message
            assert f"plan deadline of {deadline:g} s exceeded" in message
            assert answered - t0 >= deadline  # the deadline runs from the request, sent after t0
            assert answered - entered < 10 * deadline  # and fires, the plan being certain not to end first
            wait_for(lambda: not system.planner.busy, 20.0, "the planner to drop the cancelled goal")
            assert gate.stopped == 1  # the cancel reached the planner and stopped the plan
            # the dynamic parameters were pushed to the planner before the plan
            assert system.planner.get_parameter("num_knots").value == 300
            assert system.planner.get_parameter("max_time").value == deadline
            # the choreographer is back in a waiting state and plans again once the deadline allows it
            results = system.choreographer.set_parameters(
                to_parameters({"timeout_plan_deadline": 30.0, "plan_num_knots": 30}, {"timeout_plan_deadline": "double"}))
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
            # a second planner whose segment holds the start pose for 1000 s of sim time (100 s of wall
            # time, longer than this test may run): the first goal is certainly still flying below
            holder = system.runtime.add(FakePlanner(system.runtime.context, lambda i, p0, q0: Answer(
                segment=hold(p0, q0, 1000.0, step_s=1.0)), name="holder"))
            system.wait_ready(planners=["scp", "trapezoidal", "holder"])
            c = system.client
            assert c.wait_result(c.send_move([]), 10)[0] == MotionResponse.UNEXPECTED_EMPTY_STATES
            code, message, _ = c.wait_result(c.send_move([GOAL], frame_id="body"), 10)
            assert code == MotionResponse.INVALID_REFERENCE_FRAME and "'body'" in message
            code, message, _ = c.wait_result(c.send_move([((np.nan, -6.8, 5.0), (0.0, 0.0, 0.0, 1.0))]), 20)
            assert code == MotionResponse.PLAN_FAILED and "BAD_ARGUMENTS" in message and "not finite" in message
            code, message, _ = c.wait_result(c.send_move([((11.2, -6.8, 5.0), (0.0, 0.0, 0.7, 0.7))]), 20)
            assert code == MotionResponse.PLAN_FAILED and "unit quaternion" in message
            # a second goal while the first one flies is refused; then cancel the first one
            assert system.choreographer.set_parameters([Parameter("planner", value="holder")])[0].successful
            first = c.send_move([GOAL])
            wait_for(lambda: system.choreographer.state.name == "CONTROLLING", 30, "the first goal to fly")
            code, message, _ = c.wait_result(c.send_move([GOAL]), 10)
            assert code == MotionResponse.NOT_IN_WAITING_MODE and "CONTROLLING" in message
            c.cancel(first)
            assert c.wait_result(first, 10)[0] == MotionResponse.CANCELLED
            assert system.choreographer.state.name == "STOPPED" and len(holder.goals) == 1


def _fake_system(lease, answer=None, reject: str = "", on_goal=None, **chor):
    system = SimSystem(domain_id=lease.domain_id, record=False, with_planner=False,
                       choreographer_params={"planner": "fake", **chor}, simulator_params=FAST_SIM)
    fake = system.runtime.add(FakePlanner(system.runtime.context, answer, reject=reject, on_goal=on_goal))
    system.wait_ready(planners=["fake"])
    return system, fake


def test_feedback_watchdog_fires_and_cancels_the_planner_goal():
    """A planner that never answers (nor gives feedback): the watchdog fires, the deadline being far."""
    watchdog = 1.0
    with hard_timeout(60), reserve_domain_id() as lease:
        system, fake = _fake_system(lease, None, timeout_plan_response=watchdog, timeout_plan_deadline=60.0)
        with system:
            t0 = time.monotonic()
            goal = system.client.send_move([GOAL])
            wait_for(lambda: fake.goals, 20.0, "the plan request")
            heard = time.monotonic()
            code, message, _ = system.client.wait_result(goal, timeout_s=30)
            answered = time.monotonic()
            assert code == MotionResponse.PLAN_FAILED and "no feedback or result" in message, message
            assert "(watchdog)" in message
            assert answered - t0 >= watchdog and answered - heard < 10 * watchdog
            wait_for(lambda: fake.cancels, 5.0, "the cancel of the planner goal")
            assert fake.cancels[0].stamp == fake.goals[0].header.stamp


def test_a_rejected_parameter_push_is_a_plan_failure_with_the_reason():
    with hard_timeout(60), reserve_domain_id() as lease:
        system, fake = _fake_system(lease, None, reject="desired_accel")
        with system:
            code, message, _ = system.move([GOAL], timeout_s=20)
            assert code == MotionResponse.PLAN_FAILED, message
            assert "planner 'fake' rejected desired_accel = 0.0175: fake planner refuses desired_accel" in message
            assert not fake.goals  # no request is sent to a planner that refused its parameters


def test_tracking_violation_without_and_with_replanning():
    with hard_timeout(90), reserve_domain_id() as lease:
        system, fake = _fake_system(lease, jump_then_hold(), tolerance_max_time=0.2)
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
    """HALTING after a tracking violation, replanning on, localization lost: the replan starts from a
    fresh loc/pose only. None within pose_timeout after the halt's wait: CANNOT_QUERY_ROBOT_POSE, no
    replan sent; one within it: the replan flies.

    Machine speed does not enter. The fake planner freezes the simulator's clock before it answers,
    so the flight cannot reach its step (and the halt) before the test has cut localization and seen
    loc/pose go stale; only then does sim time run again. The one wall-clock window left is the
    behaviour itself: the pose comes back 0.2 s into the 3 s that the replan waits for it."""
    timeout, wait = 3.0, 0.5
    lost = [9.9, -8.0, 3.9, 12.2, -5.8, 6.0]  # 1 m around the start: dead reckoning stays inside
    first_of_case = {"freeze": False, "jump": False}

    def answer(i, p0, q0):
        seg = hold(p0, q0, 10.0)
        if first_of_case["jump"]:  # the case's plan: a step the controller lags behind; its replan: hold
            first_of_case["jump"] = False
            seg.position[seg.t >= 1.0, 0] += 0.6
        return Answer(segment=seg)

    with hard_timeout(120), reserve_domain_id() as lease:
        system = SimSystem(domain_id=lease.domain_id, record=False, with_planner=False, simulator_params=FAST_SIM,
                           choreographer_params={"planner": "fake", "tolerance_max_time": 0.2,
                                                 "enable_replanning": True, "replanning_wait": wait,
                                                 "pose_timeout": timeout})
        sim, chor, c = system.simulator, system.choreographer, system.client

        def freeze(_msg):
            if first_of_case["freeze"]:
                first_of_case["freeze"] = False
                assert sim.set_parameters(to_parameters({"real_time_factor": 1e-6}))[0].successful

        fake = system.runtime.add(FakePlanner(system.runtime.context, answer, on_goal=freeze))
        system.wait_ready(planners=["fake"])
        with system:
            for comes_back in (False, True):
                fake.goals.clear()
                wait_for(lambda: chor.current_pose() is not None, 10.0, "a fresh loc/pose")
                first_of_case.update(freeze=True, jump=True)
                goal = c.send_move([GOAL])
                wait_for(lambda: chor.state is MotionState.CONTROLLING, 20.0, "the flight (sim clock frozen)")
                assert sim.set_parameters(to_parameters({"lost_regions": lost}))[0].successful
                wait_for(lambda: chor.current_pose() is None, 3 * timeout, "loc/pose to go stale")
                assert chor.state is MotionState.CONTROLLING  # the frozen flight has not reached its step
                assert sim.set_parameters(to_parameters({"real_time_factor": FAST_SIM["real_time_factor"]}))[0] \
                    .successful
                wait_for(lambda: chor.state is MotionState.HALTING, 20.0, "the halt after the violation")
                with chor._lock:
                    wait_until = chor._motion.wait_until  # the halt + replanning_wait (monotonic)
                if comes_back:
                    wait_for(lambda wu=wait_until: time.monotonic() > wu + 0.2, 10.0, "the halt's wait to pass")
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
                    assert time.monotonic() >= wait_until + timeout  # it waited pose_timeout for a pose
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
