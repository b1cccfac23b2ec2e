"""Test doubles whose timing the test sets, so that no test depends on how fast the machine is.

* :class:`FakePlanner`: a planner node on the standard planner topics (``mob/planner_<name>/plan/*``)
  whose answers the test scripts: silence, a failure code, or a segment the test builds (a long hold,
  a jump the controller cannot track, ...), published in either order (status first is the order a
  client must survive: the two topics are not ordered), optionally only when the test releases it.
* :class:`PlanGate`: wraps the real :func:`planner_scp.scp.gusto.plan` so that the plans it selects
  cannot finish: they wait until the node stops them (preempt, cancel, shutdown) or the test releases
  them. Used where a test needs "a plan that is still running", instead of a plan that is merely slow.
  It can also make every SCP iteration last a set time (a time budget certain to run out).
* :data:`BLOCKING_PLANNER`: the same for a planner node in its own process (``python -c``).
* :func:`segment` and :func:`hold`: segments for the fake planner.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from planner_scp.core.segment import Segment
from planner_scp.ros import convert as rc
from planner_scp.ros.interface import REGISTER_TOPIC, PlanResponse, plan_topic
from planner_scp.ros.qos import LATCHED, RELIABLE

#: The Plan-goal parameters the choreographer pushes before every plan (a planner must declare them).
PLAN_GOAL_PARAMETERS = (("desired_vel", 0.2), ("desired_accel", 0.0175), ("desired_omega", 0.1745),
                        ("desired_alpha", 0.1745), ("desired_rate", 1.0), ("faceforward", False), ("max_time", 10.0))


def segment(t: np.ndarray, position: np.ndarray, orientation: np.ndarray | None = None,
            velocity: np.ndarray | None = None) -> Segment:
    """A segment through ``position`` (T, 3) at times ``t`` (zero accelerations, rates, and velocity unless given)."""
    t = np.asarray(t, float)
    zeros = np.zeros((t.size, 3))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (t.size, 1)) if orientation is None else np.asarray(orientation, float)
    v = zeros.copy() if velocity is None else np.asarray(velocity, float)
    return Segment(t, np.asarray(position, float), q, v, zeros.copy(), zeros.copy(), zeros.copy())


def hold(p0: np.ndarray, q0: np.ndarray, duration_s: float, step_s: float = 0.5) -> Segment:
    """Hold pose (p0, q0) for ``duration_s`` (sim time), a setpoint every ``step_s``."""
    t = np.arange(0.0, duration_s + 1e-9, step_s)
    return segment(t, np.tile(p0, (t.size, 1)), np.tile(q0, (t.size, 1)))


@dataclass
class Answer:
    """What the fake planner answers to one goal: ``code`` with ``message`` and, for a success, ``segment``."""

    code: int = int(PlanResponse.SUCCESS)
    message: str = "fake segment"
    segment: Segment | None = None
    status_first: bool = False  # publish the status before the segment (the order DDS may deliver anyway)
    gate: threading.Event | None = None  # answer only once this is set
    segment_gate: threading.Event | None = None  # the status at once, the segment only once this is set
    send_segment: bool = True  # False: the status names a segment that never comes
    segment_points: int | None = None  # what the status claims (default: the segment's own count)
    values: dict[str, Any] = field(default_factory=dict)


#: ``answer(goal_index, start_position, start_orientation) -> Answer | None`` (None: never answer).
AnswerFn = Callable[[int, np.ndarray, np.ndarray], "Answer | None"]


def jump_then_hold(jump_m: float = 0.6, hold_before_s: float = 0.5) -> AnswerFn:
    """First answer: hold ``hold_before_s`` then step ``jump_m`` in x (untrackable); later answers: hold the start."""
    def answer(i: int, p0: np.ndarray, q0: np.ndarray) -> Answer:
        seg = hold(p0, q0, 10.0)
        if i == 0:
            seg.position[seg.t >= hold_before_s, 0] += jump_m
        return Answer(segment=seg)
    return answer


class FakePlanner(Node):
    """Planner ``name`` on the standard planner topics, answering as ``answer`` says (see :class:`Answer`).

    ``reject``: a parameter name whose every set is refused. ``on_goal``: called with the goal message
    before the answer (e.g. to freeze the simulator's clock). ``goals`` and ``cancels`` record what came in.
    """

    def __init__(self, context: Any, answer: AnswerFn | None = None, *, name: str = "fake", reject: str = "",
                 on_goal: Callable[[Any], None] | None = None) -> None:
        super().__init__(f"planner_{name}", context=context)
        for pname, default in PLAN_GOAL_PARAMETERS:
            self.declare_parameter(pname, default)
        self.name, self.answer, self.reject, self.on_goal = name, answer, reject, on_goal
        self.goals: list = []
        self.cancels: list = []
        self.add_on_set_parameters_callback(self._on_set)
        self._status = self.create_publisher(DiagnosticStatus, plan_topic(name, "status"), RELIABLE)
        self._result = self.create_publisher(MultiDOFJointTrajectory, plan_topic(name, "result"), RELIABLE)
        self.create_subscription(PathMsg, plan_topic(name, "goal"), self._on_goal, RELIABLE)
        self.create_subscription(Header, plan_topic(name, "cancel"), self.cancels.append, RELIABLE)
        self._register = self.create_publisher(KeyValue, REGISTER_TOPIC, LATCHED)
        self._register.publish(KeyValue(key=name, value="fake planner for tests"))

    def _on_set(self, params: list) -> SetParametersResult:
        bad = [p.name for p in params if p.name == self.reject]
        if bad:
            return SetParametersResult(successful=False, reason=f"fake planner refuses {bad[0]}")
        return SetParametersResult(successful=True)

    def _on_goal(self, msg: Any) -> None:
        index = len(self.goals)
        self.goals.append(msg)
        if self.on_goal is not None:
            self.on_goal(msg)
        if self.answer is None:
            return
        p0, q0 = rc.pose_arrays(msg.poses[0].pose)
        ans = self.answer(index, p0, q0)
        if ans is None:
            return
        if ans.gate is None and ans.segment_gate is None:
            self._publish(msg.header.stamp, ans)
        else:  # later, from a thread of its own: the executor stays free
            threading.Thread(target=self._publish_later, args=(msg.header.stamp, ans), daemon=True).start()

    def _publish_later(self, stamp: Any, ans: Answer) -> None:
        if ans.gate is not None:
            ans.gate.wait()
        self._publish(stamp, ans)

    def _publish(self, stamp: Any, ans: Answer) -> None:
        values: dict[str, Any] = {"goal_id": str(rc.goal_id_of(stamp)), "response": ans.code,
                                  "response_name": PlanResponse(ans.code).name, **ans.values}
        if ans.segment is not None:
            values["segment_points"] = len(ans.segment) if ans.segment_points is None else ans.segment_points
        status = rc.make_status(plan_topic(self.name, "status"), 0 if ans.code > 0 else 2, ans.message, values)
        status_first = ans.status_first or ans.segment_gate is not None
        if status_first:
            self._status.publish(status)
        if ans.segment_gate is not None:
            ans.segment_gate.wait()
        if ans.segment is not None and ans.send_segment:
            self._result.publish(rc.segment_to_msg(ans.segment, stamp))
        if not status_first:
            self._status.publish(status)


class PlanGate:
    """Replaces :func:`planner_scp.scp.gusto.plan` (through ``monkeypatch``) for the planner nodes of this process.

    A plan whose problem ``block`` selects waits, before it starts, until the node asks it to stop
    (``should_stop``: preempted, cancelled, node shut down) or :meth:`release` is called; then the real
    planner runs (and stops at once where it was asked to). ``entered`` is set when a plan blocks.
    """

    def __init__(self, monkeypatch: Any, block: Callable[[Any], bool] = lambda problem: True,
                 iteration_delay_s: float = 0.0) -> None:
        from planner_scp.scp import gusto

        self._real = gusto.plan
        self.block = block
        self.iteration_delay_s = iteration_delay_s  # each SCP iteration of every plan takes this much longer
        self.entered = threading.Event()
        self.released = threading.Event()
        self.blocked: list = []  # problems that blocked
        self.stopped = 0  # blocked plans that ended because the node stopped them
        monkeypatch.setattr(gusto, "plan", self._plan)

    def _plan(self, problem: Any, *args: Any, **kwargs: Any) -> Any:
        should_stop = kwargs.get("should_stop") or (lambda: False)
        if self.block(problem):
            self.blocked.append(problem)
            self.entered.set()
            while not self.released.is_set():
                if should_stop():
                    self.stopped += 1
                    break
                time.sleep(0.005)
        if self.iteration_delay_s > 0:
            callback = kwargs.get("callback")

            def slow(record: Any) -> None:
                time.sleep(self.iteration_delay_s)
                if callback is not None:
                    callback(record)
            kwargs["callback"] = slow
        return self._real(problem, *args, **kwargs)

    def release(self) -> None:
        """Let every blocked plan (and every later one) run."""
        self.released.set()


#: ``python -c BLOCKING_PLANNER <ros args>``: the planner_scp node whose every plan blocks until stopped.
BLOCKING_PLANNER = """
import sys, time
import planner_scp.scp.gusto as gusto
real = gusto.plan
def plan(problem, *args, **kwargs):
    stop = kwargs.get("should_stop") or (lambda: False)
    while not stop():
        time.sleep(0.005)
    return real(problem, *args, **kwargs)
gusto.plan = plan
from planner_scp.ros.node import main
sys.exit(main(["planner_scp", *sys.argv[1:]]))
"""
