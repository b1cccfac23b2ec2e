"""The planner_scp ROS 2 node over real rclpy (loopback DDS, one domain id per test, hard timeouts).

Covers: a goal answered with a valid segment, status and initial guess; preemption and cancel;
runtime parameters (take effect on the next plan, bad values rejected with the reason);
malformed goals answered with NOT_ENOUGH_STATES / BAD_ARGUMENTS and a message.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from fakes import PlanGate
from nav_msgs.msg import Path
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_helpers import FAR_GOAL, GOAL, START, hard_timeout, make_collector, wait_for
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from choreographer_sim.ros.system import to_parameters
from planner_scp.ros import convert as rc
from planner_scp.ros.env import reserve_domain_id
from planner_scp.ros.interface import PlanResponse, plan_topic
from planner_scp.ros.node import PLAN_SWITCH_INTERVAL_S, PlannerNode
from planner_scp.ros.params import PARAMETERS
from planner_scp.ros.qos import LATCHED_SUB, RELIABLE
from planner_scp.ros.runtime import RosRuntime

pytestmark = pytest.mark.ros

KINDS = {n: s.kind for n, s in PARAMETERS.items()}


class Harness:
    """A planner node, a client that publishes goals / cancels, and a collector of its outputs."""

    def __init__(self, rt: RosRuntime, **params: object) -> None:
        self.rt = rt
        self.node = rt.add(PlannerNode(context=rt.context, parameter_overrides=to_parameters(params, KINDS)))
        self.col = rt.add(make_collector(rt.context, {
            plan_topic("scp", "status"): (DiagnosticStatus, RELIABLE),
            plan_topic("scp", "feedback"): (DiagnosticStatus, RELIABLE),
            plan_topic("scp", "result"): (MultiDOFJointTrajectory, RELIABLE),
            plan_topic("scp", "initial_guess"): (Path, RELIABLE),
            "mob/planner/register": (KeyValue, LATCHED_SUB),
        }))
        self.client = rt.add(rclpy.create_node("goal_client", context=rt.context))
        self.pub_goal = self.client.create_publisher(Path, plan_topic("scp", "goal"), RELIABLE)
        self.pub_cancel = self.client.create_publisher(Header, plan_topic("scp", "cancel"), RELIABLE)
        self.params = self.client.create_client(SetParameters, "planner_scp/set_parameters")
        wait_for(lambda: self.col.matched() and self.pub_goal.get_subscription_count() > 0
                 and self.pub_cancel.get_subscription_count() > 0 and self.params.service_is_ready(),
                 10.0, "planner topics and parameter service")
        self._ns = 1_000_000_000

    def send(self, poses, frame: str = "world") -> str:
        self._ns += 1_000_000
        stamp = rc.ns_to_stamp(self._ns)
        self.pub_goal.publish(rc.make_path(poses, stamp, frame))
        return str(rc.goal_id_of(stamp))

    def cancel(self, goal_id: str) -> None:
        sec, nsec = goal_id.split(".")
        self.pub_cancel.publish(rc.header(rc.ns_to_stamp(int(sec) * 1_000_000_000 + int(nsec))))

    def statuses(self, goal_id: str) -> list[dict[str, str]]:
        out = []
        for m in self.col.get(plan_topic("scp", "status")):
            v = rc.status_values(m)
            if v["goal_id"] == goal_id:
                out.append({**v, "_message": m.message, "_level": rc.status_level(m)})
        return out

    def status(self, goal_id: str, timeout_s: float = 20.0) -> dict[str, str]:
        return wait_for(lambda: (self.statuses(goal_id) or [None])[0], timeout_s, f"status of goal {goal_id}")

    def answer(self, goal_id: str, timeout_s: float = 20.0) -> tuple[dict[str, str], MultiDOFJointTrajectory | None]:
        """The goal's status and its segment, joined by the rule of docs/ros_interface.md: the segment is
        published first, on another topic, and the status names its point count (``segment_points``);
        no ``segment_points``, no segment."""
        st = self.status(goal_id, timeout_s)
        if "segment_points" not in st:
            return st, None
        seg = wait_for(lambda: self.results(goal_id), timeout_s, f"the segment of goal {goal_id}")[0]
        assert len(seg.points) == int(st["segment_points"]), (len(seg.points), st)
        return st, seg

    def results(self, goal_id: str) -> list[MultiDOFJointTrajectory]:
        return [m for m in self.col.get(plan_topic("scp", "result")) if str(rc.goal_id_of(m.header.stamp)) == goal_id]

    def feedback(self, goal_id: str) -> list[dict[str, str]]:
        return [v for m in self.col.get(plan_topic("scp", "feedback")) if (v := rc.status_values(m))["goal_id"] == goal_id]

    def set_parameters(self, **values: object):
        req = SetParameters.Request()
        req.parameters = [p.to_parameter_msg() for p in to_parameters(values, KINDS)]
        fut = self.params.call_async(req)
        wait_for(fut.done, 10.0, "set_parameters response")
        return fut.result().results


def _check_segment(msg: MultiDOFJointTrajectory, start, goal, n_knots: int) -> None:
    seg = rc.msg_to_segment(msg)
    assert msg.joint_names == ["body"] and msg.header.frame_id == "world"
    assert len(seg) == n_knots + 1  # knot spacing < 1 s: one setpoint per knot
    assert np.all(np.diff(seg.t) > 0) and seg.t[0] == 0.0
    np.testing.assert_allclose(seg.position[0], start[0], atol=1e-9)
    assert np.linalg.norm(seg.position[-1] - np.asarray(goal[0])) <= 0.01 + 1e-6
    assert np.allclose(np.linalg.norm(seg.orientation, axis=1), 1.0, atol=1e-6)
    assert np.linalg.norm(seg.velocity[-1]) == 0.0 and np.linalg.norm(seg.accel[-1]) == 0.0
    # accelerations respect the default limits (accel 0.0175 m/s^2, speed 0.2 m/s), 1 % slack
    assert np.max(np.linalg.norm(seg.accel, axis=1)) <= 0.0175 * 1.01
    assert np.max(np.linalg.norm(seg.velocity, axis=1)) <= 0.2 * 1.01
    # consecutive setpoints are consistent with constant acceleration in between
    p, _, _, _ = seg.sample_many(seg.t[1:] - 1e-9)
    assert np.max(np.linalg.norm(p - seg.position[1:], axis=1)) < 1e-3


def test_goal_answered_with_segment_status_and_guess():
    sys.setswitchinterval(0.005)  # CPython's default, whatever earlier tests left
    with hard_timeout(60), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=30)
        reg = wait_for(lambda: h.col.get("mob/planner/register"), 5.0, "registration")
        assert reg[0].key == "scp" and reg[0].value
        # the worker re-takes the GIL promptly beside busy threads (bench/gil_contention.py)
        assert sys.getswitchinterval() <= PLAN_SWITCH_INTERVAL_S
        gid = h.send([START, GOAL])
        st, seg = h.answer(gid)
        assert st["response"] == "1" and st["response_name"] == "SUCCESS" and st["_level"] == 0
        for key in ("initial_guess", "scp_iterations", "qp_iterations", "newton_steps", "solve_time_s",
                    "newton_time_s", "cost", "num_knots"):
            assert key in st, key
        assert st["initial_guess"].startswith("auto:")  # the default guess, with the candidate it chose
        assert int(st["scp_iterations"]) >= 1 and int(st["qp_iterations"]) > 0 and int(st["newton_steps"]) >= 0
        assert 0.0 <= float(st["newton_time_s"]) <= float(st["solve_time_s"])
        assert math.isfinite(float(st["cost"])) and st["num_knots"] == "30"
        assert st["segment_points"] == "31" and seg is not None  # the join key: the segment's point count
        _check_segment(seg, START, GOAL, 30)
        guess = wait_for(lambda: [m for m in h.col.get(plan_topic("scp", "initial_guess"))
                                  if str(rc.goal_id_of(m.header.stamp)) == gid], 5.0, "the initial guess")
        assert len(guess) == 1 and len(guess[0].poses) == 31  # published after the status (analysis only)
        fb = h.feedback(gid)
        assert fb and {"scp_iteration", "qp_iterations", "perc_complete", "secs_remaining"} <= set(fb[-1])
        # exactly one status and one segment per goal: a second goal is answered, the first not again
        st2, _ = h.answer(h.send([START, GOAL]))
        assert st2["response"] == "1"
        assert len(h.statuses(gid)) == 1 and len(h.results(gid)) == 1


def test_already_there_names_its_hold_segment():
    with hard_timeout(45), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=30)
        st, seg = h.answer(h.send([START, START]))
        assert st["response_name"] == "ALREADY_THERE" and st["segment_points"] == "1"
        assert seg is not None and len(seg.points) == 1
        failed, seg = h.answer(h.send([START]))
        assert failed["response_name"] == "NOT_ENOUGH_STATES" and "segment_points" not in failed and seg is None


def test_preempt_and_cancel(monkeypatch):
    """A plan to FAR_GOAL cannot finish (PlanGate: it waits until the node stops it), so it is certainly
    still running when the next goal preempts it and when the cancel arrives."""
    gate = PlanGate(monkeypatch, block=lambda problem: np.allclose(problem.goal.position, FAR_GOAL[0]))
    with hard_timeout(90), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=300)
        slow = h.send([START, FAR_GOAL])
        assert gate.entered.wait(20.0), "the slow plan did not start"
        wait_for(lambda: h.feedback(slow), 10.0, "feedback of the running plan")
        assert [r.successful for r in h.set_parameters(num_knots=30)] == [True]  # served while solving
        fast = h.send([START, GOAL])
        st = h.status(slow, 10.0)  # PREEMPTED is published by the goal callback, not after the solver stops
        assert st["response"] == "0" and st["response_name"] == "PREEMPTED" and fast in st["_message"]
        assert "segment_points" not in st
        st2, seg = h.answer(fast, 30.0)
        assert st2["response"] == "1" and st2["num_knots"] == "30" and seg is not None
        _check_segment(seg, START, GOAL, 30)
        assert gate.stopped == 1  # the preempted plan was stopped, never released

        assert [r.successful for r in h.set_parameters(num_knots=300)] == [True]
        gate.entered.clear()
        slow2 = h.send([START, FAR_GOAL])
        assert gate.entered.wait(20.0), "the second slow plan did not start"
        h.cancel(slow2)
        st3 = h.status(slow2, 10.0)
        assert st3["response"] == "2" and st3["response_name"] == "CANCELLED" and st3["_level"] == 1
        wait_for(lambda: not h.node.busy, 30.0, "the worker to stop")
        assert gate.stopped == 2
        # nothing more for either goal: the next goal's answer comes after anything they could still send
        st4, _ = h.answer(h.send([START, GOAL]))
        assert st4["response"] == "1"
        assert not h.results(slow2) and not h.results(slow)
        assert len(h.statuses(slow2)) == 1 and len(h.statuses(slow)) == 1


def test_the_plan_budget_stops_the_solver(monkeypatch):
    """max_time is GuSTO's time_limit_s: with every SCP iteration made to last 0.5 s (PlanGate) and a
    0.2 s budget, the loop stops before its second iteration whatever the machine's speed."""
    PlanGate(monkeypatch, block=lambda problem: False, iteration_delay_s=0.5)
    with hard_timeout(60), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=30, max_time=0.2, initial_guess="cold")
        st, seg = h.answer(h.send([START, FAR_GOAL]))
        assert st["response_name"] == "NO_PATH_EXISTS" and seg is None, st
        assert "time limit 0.2 s reached after 1 SCP iterations" in st["_message"], st
        assert st["scp_iterations"] == "1" and st["plan_status"] == "max_iterations"


def test_parameters_take_effect_and_bad_values_are_rejected():
    with hard_timeout(60), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=30)
        gid = h.send([START, GOAL])
        assert h.status(gid)["num_knots"] == "30"
        ok = h.set_parameters(num_knots=24, max_iterations=15, desired_rate=5.0, initial_guess="cold",
                              osqp_eps_abs=1e-4)
        assert all(r.successful for r in ok), [r.reason for r in ok]
        assert h.node.get_parameter("num_knots").value == 24
        gid2 = h.send([START, GOAL])
        st = h.status(gid2)
        assert st["response"] == "1" and st["num_knots"] == "24"
        seg = rc.msg_to_segment(wait_for(lambda: h.results(gid2), 5.0, "result")[0])
        assert np.max(np.diff(seg.t)) <= 1.0 / 5.0 + 1e-9  # desired_rate 5 Hz subdivides the 0.58 s knots
        bad = {
            "max_iterations": (0, "max_iterations must be an integer in [1, 1000]"),
            "initial_guess": ("warm", "initial_guess must be one of cold, nn, auto"),
            "desired_vel": (-0.1, "desired_vel must be in (0, 1]"),
            "environment": ("mars", "cannot load environment 'mars'"),
            "horizon_rule": ("sometimes", "horizon_rule must be one of auto, fixed"),
            "model_path": ("/nonexistent/model.pt", "does not exist"),
            "osqp_eps_rel": (float("nan"), "must be finite"),
        }
        for name, (value, reason) in bad.items():
            (res,) = h.set_parameters(**{name: value})
            assert not res.successful and reason in res.reason, (name, res.reason)
        (res,) = h.set_parameters(num_knots=2.5)  # wrong type: rclpy's own check
        assert not res.successful and "type" in res.reason.lower()
        assert h.node.get_parameter("num_knots").value == 24 and h.node.get_parameter("max_iterations").value == 15


@pytest.mark.parametrize(("poses", "frame", "code", "text"), [
    ([], "world", -1, "at least 2 poses"),
    ([START], "world", -1, "at least 2 poses"),
    ([START, ((float("nan"), -6.8, 5.0), (0.0, 0.0, 0.0, 1.0))], "world", -8, "poses[1].position is not finite"),
    ([START, ((11.2, -6.8, 5.0), (0.0, 0.0, 0.5, 0.5))], "world", -8, "poses[1].orientation must be a unit quaternion"),
    ([START, GOAL], "body", -8, "frame_id is 'body', expected 'world'"),
    ([START, ((20.0, -6.8, 5.0), (0.0, 0.0, 0.0, 1.0))], "world", -8, "goal.position"),
])
def test_malformed_goals(poses, frame, code, text):
    with hard_timeout(45), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=30)
        gid = h.send(poses, frame)
        st = h.status(gid)
        assert int(st["response"]) == code and text in st["_message"], st
        assert st["_level"] == 2 and st["response_name"] == PlanResponse(code).name
        assert not h.results(gid)
        # the node still plans afterwards
        assert h.status(h.send([START, GOAL]))["response"] == "1"


def test_parameter_overrides_are_validated_at_start():
    with (hard_timeout(30), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt,
          pytest.raises(ValueError, match="max_iterations must be an integer")):
            PlannerNode(context=rt.context, parameter_overrides=[Parameter("max_iterations", value=0)])


def test_a_stalled_plan_names_its_restart_in_the_status():
    """A virtual obstacle walled across the module leaves no way through: the plan stalls against it,
    restarts once from the geometric path (scp.gusto), fails, and its status says so (``restart``)."""
    from visualization_msgs.msg import MarkerArray

    from planner_scp.core.problem import Box
    from planner_scp.files.resources import config_dir
    from planner_scp.files.zones import load_zone_file
    from planner_scp.ros.interface import ZONES_TOPIC
    from planner_scp.ros.qos import LATCHED

    iss = load_zone_file(config_dir() / "zones" / "iss.yaml")
    wall = Box(np.array([9.0, -6.3, 3.0]), np.array([13.0, -6.1, 7.0]))  # 0.5 m beyond GOAL, 0.7 m beyond START
    with hard_timeout(150), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=20, initial_guess="cold")
        pub = h.client.create_publisher(MarkerArray, ZONES_TOPIC, LATCHED)
        pub.publish(rc.zones_to_markers(iss.keep_in, iss.keep_out, rc.ns_to_stamp(1), obstacles=[wall]))
        wait_for(lambda: h.node.zones.obstacles, 10.0, "the zones with the wall")
        st = h.status(h.send([START, ((10.9, -5.6, 4.9), START[1])]), timeout_s=60)
        assert st["response_name"] != "SUCCESS" and st["keep_out_zones"] == "1", st
        assert st["restart"].startswith("geometric after SCP iteration "), st
        ok = h.status(h.send([START, GOAL]), timeout_s=30)  # a move this side of the wall: no restart
        assert ok["response_name"] == "SUCCESS" and "restart" not in ok, ok


def test_a_plan_through_a_virtual_obstacle_on_a_fine_grid_reports_its_coarse_start():
    """The node's plan status carries ``coarse_knots`` where the plan began on the coarse grid (a cold
    line through a box at N = 400: scp.gusto's coarse start), and its counts include that start's."""
    from visualization_msgs.msg import MarkerArray

    from planner_scp.core.problem import Box
    from planner_scp.files.resources import config_dir
    from planner_scp.files.zones import load_zone_file
    from planner_scp.ros.interface import ZONES_TOPIC
    from planner_scp.ros.qos import LATCHED

    iss = load_zone_file(config_dir() / "zones" / "iss.yaml")
    box = Box(np.array([11.05, -6.6, 4.95]), np.array([11.25, -6.4, 5.15]))  # across the START -> FAR_GOAL line
    with hard_timeout(150), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=400, initial_guess="cold")
        pub = h.client.create_publisher(MarkerArray, ZONES_TOPIC, LATCHED)
        pub.publish(rc.zones_to_markers(iss.keep_in, iss.keep_out, rc.ns_to_stamp(1), obstacles=[box]))
        wait_for(lambda: h.node.zones.obstacles, 10.0, "the zones with the box")
        st = h.status(h.send([START, FAR_GOAL]), timeout_s=60)
        assert st["response_name"] == "SUCCESS" and st["coarse_knots"] == "40", st
        assert int(st["scp_iterations"]) >= 2 and int(st["qp_iterations"]) >= int(st["scp_iterations"]), st
        assert [r.successful for r in h.set_parameters(coarse_start=False)] == [True]
        off = h.status(h.send([START, FAR_GOAL]), timeout_s=60)
        assert off["response_name"] == "SUCCESS" and "coarse_knots" not in off, off
