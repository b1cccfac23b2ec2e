"""The controller interface on topics, for a choreographer and a simulator in separate processes.

Astrobee's choreographer drives GNC through the ``gnc/control`` action; here, as everywhere in this
package, an action is a set of topics with standard messages (the goal id is the goal's stamp):

===========================  ==========================================  =====================================
``gnc/control/goal``         trajectory_msgs/MultiDOFJointTrajectory     fly this segment from now (NOMINAL);
                                                                         stamp = control goal id
``gnc/control/cancel``       std_msgs/Header                             stop: hold the current pose (STOP);
                                                                         stamp = the goal to stop
``gnc/control/feedback``     diagnostic_msgs/DiagnosticStatus            goal_id, start_ns, stamp_ns, sim_time_s,
                                                                         progress, error_position/attitude/
                                                                         velocity/omega (m, rad, m/s, rad/s),
                                                                         at ``control_feedback_rate_hz`` of sim
                                                                         time
``gnc/control/result``       diagnostic_msgs/DiagnosticStatus            once per goal that ran to its end:
                                                                         response 1 (SUCCESS), the final errors,
                                                                         the estimated end pose
===========================  ==========================================  =====================================

:class:`ControlServer` serves them from a :class:`~choreographer_sim.ros.sim_node.SimulatorNode`
(the ``simulator`` executable); :class:`RemoteControl` is the choreographer's side, with the
interface of the in-process controller (``execute``, ``stop``), so the ``choreographer``
executable needs no simulator in its process. In the one-process system the choreographer calls
the simulator directly and these topics are not used.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from choreographer_sim.ros.sim_node import ControlDone, ControlFeedback, SimulatorNode
from choreographer_sim.simulator import TrackingErrors
from planner_scp.core.segment import Segment
from planner_scp.ros import convert as rc
from planner_scp.ros.qos import RELIABLE

GOAL_TOPIC = "gnc/control/goal"
CANCEL_TOPIC = "gnc/control/cancel"
FEEDBACK_TOPIC = "gnc/control/feedback"
RESULT_TOPIC = "gnc/control/result"
CONTROL_SUCCESS = 1
#: default rate of gnc/control/feedback, Hz of sim time (the tracking-tolerance check's resolution)
FEEDBACK_RATE_HZ = 10.0


def _errors(values: dict[str, str]) -> TrackingErrors:
    return TrackingErrors(*(float(values.get(f"error_{k}", "nan")) for k in ("position", "attitude", "velocity",
                                                                            "omega")))


def _error_values(e: TrackingErrors | None) -> dict[str, float]:
    if e is None:
        return {}
    return {"error_position": e.position, "error_attitude": e.attitude, "error_velocity": e.velocity,
            "error_omega": e.omega}


class ControlServer:
    """Serves ``gnc/control/*`` from a simulator node (see the module docstring)."""

    def __init__(self, sim: SimulatorNode, feedback_rate_hz: float = FEEDBACK_RATE_HZ) -> None:
        self.sim = sim
        self._period = 1.0 / feedback_rate_hz
        self._lock = threading.Lock()
        self._goal: str | None = None
        self._next_feedback = 0.0
        self._pub_feedback = sim.create_publisher(DiagnosticStatus, FEEDBACK_TOPIC, RELIABLE)
        self._pub_result = sim.create_publisher(DiagnosticStatus, RESULT_TOPIC, RELIABLE)
        # a group of their own: faster than real time the simulator's step timer is always due, and
        # in its (the node's default, mutually exclusive) group a goal would wait behind it for ever
        group = MutuallyExclusiveCallbackGroup()
        sim.create_subscription(MultiDOFJointTrajectory, GOAL_TOPIC, self._on_goal, RELIABLE, raw=True,
                                callback_group=group)
        sim.create_subscription(Header, CANCEL_TOPIC, self._on_cancel, RELIABLE, callback_group=group)

    def _on_goal(self, data: bytes) -> None:
        try:
            segment, stamp, _frame = rc.cdr_to_segment(data)
        except ValueError as exc:
            self.sim.get_logger().warning(f"unreadable control goal: {exc}")
            return
        goal = str(rc.goal_id_of(stamp))
        with self._lock:
            self._goal = goal
            self._next_feedback = -1.0
        self.sim.execute(segment, lambda fb: self._feedback(goal, fb), lambda done: self._done(goal, done))

    def _on_cancel(self, msg: Header) -> None:
        goal = str(rc.goal_id_of(msg.stamp))
        with self._lock:
            if goal != self._goal:
                return
            self._goal = None
        self.sim.stop()

    def _feedback(self, goal: str, fb: ControlFeedback) -> None:
        with self._lock:
            if goal != self._goal or fb.sim_time < self._next_feedback:
                return
            self._next_feedback = fb.sim_time + self._period
        values = {"goal_id": goal, "start_ns": fb.start_ns, "stamp_ns": fb.stamp_ns, "sim_time_s": f"{fb.sim_time:.6f}", "progress": fb.progress,
                  **_error_values(fb.errors)}
        self._pub_feedback.publish(rc.make_status(FEEDBACK_TOPIC, 0, "nominal", values, "simulator"))

    def _done(self, goal: str, done: ControlDone) -> None:
        with self._lock:
            if goal != self._goal:
                return
            self._goal = None
        p, q = done.position, done.orientation
        values = {"goal_id": goal, "response": CONTROL_SUCCESS, "response_name": "SUCCESS", "stamp_ns": done.stamp_ns,
                  "sim_time_s": f"{done.sim_time:.6f}", **_error_values(done.errors),
                  "position": " ".join(f"{v:.9g}" for v in p), "orientation": " ".join(f"{v:.9g}" for v in q)}
        self._pub_result.publish(rc.make_status(RESULT_TOPIC, 0, "segment completed", values, "simulator"))


class RemoteControl:
    """The choreographer's controller over ``gnc/control/*`` (``execute``/``stop`` as the in-process one)."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self._lock = threading.Lock()
        self._goal: str | None = None
        self._on_feedback: Callable[[ControlFeedback], None] | None = None
        self._on_done: Callable[[ControlDone], None] | None = None
        self._last_ns = 0
        self._pub_goal = node.create_publisher(MultiDOFJointTrajectory, GOAL_TOPIC, RELIABLE)
        self._pub_cancel = node.create_publisher(Header, CANCEL_TOPIC, RELIABLE)
        node.create_subscription(DiagnosticStatus, FEEDBACK_TOPIC, self._feedback, RELIABLE)
        node.create_subscription(DiagnosticStatus, RESULT_TOPIC, self._result, RELIABLE)

    def ready(self) -> bool:
        """Whether a simulator serves the control topics."""
        return self._pub_goal.get_subscription_count() > 0

    def execute(self, segment: Segment, on_feedback: Callable[[ControlFeedback], None] | None = None,
                on_done: Callable[[ControlDone], None] | None = None) -> int:
        """Send ``segment``; returns the goal's stamp (ns): the start the simulator reports comes with its feedback."""
        ns = max(self.node.get_clock().now().nanoseconds, self._last_ns + 1)
        self._last_ns = ns
        stamp = rc.ns_to_stamp(ns)
        with self._lock:
            self._goal = str(rc.goal_id_of(stamp))
            self._on_feedback, self._on_done = on_feedback, on_done
        self._pub_goal.publish(rc.segment_to_cdr(segment, stamp, "world"))
        return ns

    def stop(self) -> None:
        """Hold the current pose; no done call follows."""
        with self._lock:
            goal, self._goal = self._goal, None
            self._on_feedback = self._on_done = None
        if goal is not None:
            sec, _, nsec = goal.partition(".")
            self._pub_cancel.publish(rc.header(rc.goal_stamp(rc.GoalId(int(sec), int(nsec)))))

    def _callbacks(self, values: dict[str, str]) -> tuple[Any, Any]:
        with self._lock:
            if values.get("goal_id") != self._goal:
                return None, None
            return self._on_feedback, self._on_done

    def _feedback(self, msg: DiagnosticStatus) -> None:
        values = rc.status_values(msg)
        on_feedback, _ = self._callbacks(values)
        if on_feedback is None:
            return
        on_feedback(ControlFeedback(float(values["sim_time_s"]), float(values["progress"]), _errors(values), None,
                                    int(values.get("stamp_ns", "0")), int(values.get("start_ns", "0"))))

    def _result(self, msg: DiagnosticStatus) -> None:
        values = rc.status_values(msg)
        _, on_done = self._callbacks(values)
        with self._lock:
            if values.get("goal_id") == self._goal:
                self._goal = None
                self._on_feedback = self._on_done = None
        if on_done is None:
            return
        pos = np.array([float(v) for v in values.get("position", "nan nan nan").split()])
        quat = np.array([float(v) for v in values.get("orientation", "nan nan nan nan").split()])
        errors = _errors(values) if "error_position" in values else None
        on_done(ControlDone(float(values["sim_time_s"]), errors, pos, quat, int(values.get("stamp_ns", "0"))))
