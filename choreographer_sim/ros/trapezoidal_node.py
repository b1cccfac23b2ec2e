"""Node ``planner_trapezoidal``: the trapezoidal baseline on the same topics as planner_scp.

Registers as ``trapezoidal`` on mob/planner/register and answers on
``mob/planner_trapezoidal/plan/{goal,cancel,feedback,status,result}`` exactly like the SCP node
(same message layout and Plan response codes), so the choreographer treats both alike. It plans
synchronously in the goal callback (well under a millisecond), hence cancel never finds a goal in
flight. Parameters: the Plan-goal fields the choreographer pushes (desired_vel/accel/omega/alpha/
rate, faceforward, max_time) plus Astrobee's planner_trapezoidal.config (epsilon, faceforward_shim).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from choreographer_sim.trapezoidal import TrapezoidalSettings, plan_trapezoidal
from planner_scp.ros import convert as rc
from planner_scp.ros.interface import REGISTER_TOPIC, PlanResponse, level_for, plan_topic
from planner_scp.ros.qos import LATCHED, RELIABLE
from planner_scp.ros.requests import check_request

NAME = "trapezoidal"
DESCRIPTION = "Trapezoidal path planner"

_PARAMS: dict[str, tuple[Any, str, Any]] = {
    "desired_vel": (0.2, "m/s", lambda v: v > 0),
    "desired_accel": (0.0175, "m/s^2", lambda v: v > 0),
    "desired_omega": (0.1745, "rad/s", lambda v: v > 0),
    "desired_alpha": (0.1745, "rad/s^2", lambda v: v > 0),
    "desired_rate": (1.0, "Hz, setpoints at least every half period", lambda v: 1.0 <= v <= 62.5),
    "faceforward": (False, "rotate to face the direction of travel first", lambda v: True),
    "max_time": (10.0, "s, accepted for interface compatibility (a trapezoidal plan is closed-form)", lambda v: v >= 0),
    "epsilon": (1e-3, "smallest distance / angle that counts as motion", lambda v: 1e-6 <= v <= 0.1),
    "faceforward_shim": (0.2, "m, shortest leg flown face-forward", lambda v: 0.0 <= v <= 10.0),
}


class TrapezoidalPlannerNode(Node):
    """Astrobee's trapezoidal planner as a registered planner (see the module docstring)."""

    def __init__(self, *, context: Any = None, parameter_overrides: Sequence[Parameter] | None = None,
                 frame_id: str = "world") -> None:
        super().__init__(f"planner_{NAME}", context=context,
                         parameter_overrides=list(parameter_overrides) if parameter_overrides else None)
        self.frame_id = frame_id
        for name, (default, desc, _check) in _PARAMS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=desc))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._pub_register = self.create_publisher(KeyValue, REGISTER_TOPIC, LATCHED)
        self._pub_status = self.create_publisher(DiagnosticStatus, plan_topic(NAME, "status"), RELIABLE)
        self._pub_feedback = self.create_publisher(DiagnosticStatus, plan_topic(NAME, "feedback"), RELIABLE)
        self._pub_result = self.create_publisher(MultiDOFJointTrajectory, plan_topic(NAME, "result"), RELIABLE)
        self.create_subscription(Path, plan_topic(NAME, "goal"), self._on_goal, RELIABLE)
        self.create_subscription(Header, plan_topic(NAME, "cancel"), self._on_cancel, RELIABLE)
        self._pub_register.publish(KeyValue(key=NAME, value=DESCRIPTION))

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            spec = _PARAMS.get(p.name)
            if spec is not None and not spec[2](p.value):
                return SetParametersResult(successful=False, reason=f"{p.name} = {p.value!r} is out of range ({spec[1]})")
        return SetParametersResult(successful=True)

    def settings(self) -> TrapezoidalSettings:
        """The current parameters as planner settings."""
        g = {name: self.get_parameter(name).value for name in _PARAMS}
        return TrapezoidalSettings(desired_vel=g["desired_vel"], desired_accel=g["desired_accel"],
                                   desired_omega=g["desired_omega"], desired_alpha=g["desired_alpha"],
                                   desired_rate=g["desired_rate"], faceforward=g["faceforward"],
                                   faceforward_shim=g["faceforward_shim"], epsilon=g["epsilon"])

    def _on_goal(self, msg: Path) -> None:
        t0 = time.perf_counter()
        request = rc.path_to_request(msg)
        rejection = check_request(request, self.frame_id)
        segment = None
        if rejection is not None:
            code, message = rejection.code, rejection.message
        else:
            code, message, segment = plan_trapezoidal(
                [(p.position, p.orientation) for p in request.poses], self.settings())
        values = {"goal_id": str(request.goal_id), "planner": NAME, "response": int(code),
                  "response_name": code.name, "solve_time_s": time.perf_counter() - t0}
        if segment is not None and code > 0:
            self._pub_result.publish(rc.segment_to_cdr(segment, msg.header.stamp, self.frame_id))
            values.update({"segment_points": len(segment), "segment_duration_s": segment.duration})
        self._pub_status.publish(rc.make_status(plan_topic(NAME, "status"), level_for(code), message, values, NAME))

    def _on_cancel(self, msg: Header) -> None:
        self.get_logger().info(f"cancel for goal {rc.goal_id_of(msg.stamp)}: nothing in flight (plans are synchronous)")

    def destroy_node(self) -> None:
        """Unregister (empty description), then destroy."""
        try:
            self._pub_register.publish(KeyValue(key=NAME, value=""))
        except Exception:  # noqa: BLE001, S110 - the context may already be shut down
            pass
        super().destroy_node()


__all__ = ["DESCRIPTION", "NAME", "PlanResponse", "TrapezoidalPlannerNode"]
