"""Node ``choreographer``: Astrobee's mobility choreographer, standing in for the flight one.

Interface (relative names):

==============================  =================================  ==========================================
``mob/motion/goal``             nav_msgs/Path (subscribed)         a MOVE: the states to visit; header.stamp
                                                                   is the goal id, frame_id ``world`` or empty
``mob/motion/cancel``           std_msgs/Header (subscribed)       cancels the goal with that stamp
``mob/motion/result``           diagnostic_msgs/DiagnosticStatus   one per goal: Astrobee Motion response code
``mob/motion/feedback``         diagnostic_msgs/DiagnosticStatus   state, perc_complete, secs_remaining
``mob/state``                   diagnostic_msgs/DiagnosticStatus   FSM state (transient local)
``mob/choreographer/segment``   nav_msgs/Path                      the segment being flown (transient local)
``mob/mapper/zones``            visualization_msgs/MarkerArray     keep-in / keep-out zones (transient local)
``mob/planner/register``        diagnostic_msgs/KeyValue (sub.)    planner registry (empty value: unregister)
``loc/pose``                    geometry_msgs/PoseStamped (sub.)   the robot pose (stale -> no pose)
==============================  =================================  ==========================================

A MOVE (Astrobee's FSM, transitions [4] [5] [6] [8] [11] [12]; replanning [9] [10] [13] [24]):

1. Accepted only in IDLE/STOPPED (else NOT_IN_WAITING_MODE); empty -> UNEXPECTED_EMPTY_STATES;
   frame other than ``world`` -> INVALID_REFERENCE_FRAME; no loc/pose within ``pose_timeout`` before
   or after the goal -> CANNOT_QUERY_ROBOT_POSE;
   within (tolerance_pos, tolerance_att) of every requested state -> ALREADY_THERE.
2. PLANNING: the current pose is prepended; the ``planner`` parameter picks a registered planner
   (else PLAN_FAILED). Once its topics and parameter service are up (``timeout_plan_connected``),
   the choreographer pushes Astrobee's Plan-goal fields (desired_vel/accel/omega/alpha/rate from the
   flight mode, faceforward, max_time) and the dynamic ``plan_*`` parameters through the planner's
   rcl_interfaces SetParameters service (a rejected value -> PLAN_FAILED with the planner's reason),
   then publishes the request. Deadline ``timeout_plan_deadline`` and watchdog
   ``timeout_plan_response`` (no feedback/status/result for that long) both cancel the planner goal
   and end in PLAN_FAILED. Any planner response <= 0 is PLAN_FAILED with the planner's message.
   A success is joined with its segment by goal id and ``segment_points`` (docs/ros_interface.md,
   "Joining a goal's status and its segment"): the segment may arrive before or after its status.
3. Validation (``enable_validation``): :func:`choreographer_sim.validation.check_segment` ->
   VIOLATES_* codes; the robot does not move.
4. CONTROLLING: the segment is flown by the simulator's controller from now; position/attitude
   errors above the flight mode's tolerances for ``tolerance_max_time`` (sim time) ->
   TOLERANCE_VIOLATION_* (the robot stops), or, with ``enable_replanning``, HALTING then a replan from
   the current pose (REPLANNING; failed replans retry after ``replanning_wait`` up to
   ``max_replanning_attempts``, then REPLAN_FAILED). At the end the endpoint error is checked
   (TOLERANCE_VIOLATION_POSITION_ENDPOINT) else SUCCESS. Afterwards the state is STOPPED.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, ParameterValue, SetParametersResult
from rcl_interfaces.srv import ListParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from choreographer_sim import motion
from choreographer_sim.codes import FlightMode, MotionResponse, MotionState, flight_modes, level_for
from choreographer_sim.validation import check_segment
from choreographer_sim.zones import ZoneSet, boxes_from_flat, default_zones, load_zones
from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.core.segment import Segment
from planner_scp.files.environment import load_environment
from planner_scp.ros import convert as rc
from planner_scp.ros.interface import REGISTER_TOPIC, ZONES_TOPIC, GoalId, PlanResponse, plan_topic
from planner_scp.ros.qos import LATCHED, LATCHED_SUB, RELIABLE

#: Astrobee's hazard input (ff_msgs/Hazard carries a geometry_msgs/PointStamped; here the point itself).
HAZARD_TOPIC = "mob/mapper/hazard"
#: loc/pose subscription: reliable, keep only the newest sample.
LATEST_POSE = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_LAST)

TICK_PERIOD_S = 0.05
#: A parameter-service request unanswered this long is sent again (same values: idempotent). A planner
#: restarted after a crash is "ready" at once through the dead process's endpoints, which DDS keeps for
#: its lease (20 s); a request sent before the new process's service matched is lost, not failed.
SERVICE_RETRY_S = 1.0
FEEDBACK_PERIOD_S = 1.0
_KINDS = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
          "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING,
          "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY}


class ControlInterface(Protocol):
    """What the choreographer needs from the controller (SimulatorNode implements it)."""

    def execute(self, segment: Segment, on_feedback: Callable[[Any], None] | None = None,
                on_done: Callable[[Any], None] | None = None) -> int:
        """Fly ``segment`` from now; feedback every control step, one done call; returns the start stamp (ns)."""
        ...

    def stop(self) -> None:
        """Hold the current pose (cancels the segment, no done call)."""
        ...


def _stamp_id(ns: int) -> GoalId:
    """A stamp in ns as ``sec.nanosec`` (the exact text form of the sim-time stamps in the bag)."""
    return GoalId(int(ns) // 1_000_000_000, int(ns) % 1_000_000_000)


def _param_value(value: Any) -> ParameterValue:
    pv = ParameterValue()
    if isinstance(value, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, value
    else:
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, str(value)
    return pv


class PlannerClient:
    """The topics and parameter services of one registered planner."""

    def __init__(self, node: ChoreographerNode, name: str, description: str) -> None:
        self.name = name
        self.description = description
        self.registered = True
        self.declared: set[str] | None = None
        self.pub_goal = node.create_publisher(Path, plan_topic(name, "goal"), RELIABLE)
        self.pub_cancel = node.create_publisher(Header, plan_topic(name, "cancel"), RELIABLE)
        node.create_subscription(DiagnosticStatus, plan_topic(name, "status"),
                                 lambda m: node._on_plan_status(name, m), RELIABLE)
        node.create_subscription(DiagnosticStatus, plan_topic(name, "feedback"),
                                 lambda m: node._on_plan_feedback(name, m), RELIABLE)
        # raw: the segment is decoded straight from CDR (faster than rclpy's message objects)
        node.create_subscription(MultiDOFJointTrajectory, plan_topic(name, "result"),
                                 lambda data: node._on_plan_result(name, data), RELIABLE, raw=True)
        self.set_params = node.create_client(SetParameters, f"planner_{name}/set_parameters")
        self.list_params = node.create_client(ListParameters, f"planner_{name}/list_parameters")

    def ready(self) -> bool:
        """Goal topic matched and both parameter services up: a plan request can go out."""
        return (self.pub_goal.get_subscription_count() > 0 and self.set_params.service_is_ready()
                and self.list_params.service_is_ready())


@dataclass
class _Motion:
    """The goal in progress."""

    goal_id: GoalId
    states: list[tuple[np.ndarray, np.ndarray]]  # requested (without the prepended current pose)
    mode: FlightMode
    received: float
    planner: str = ""
    plan_ids: list[GoalId] = field(default_factory=list)  # every plan goal this motion sent, in order
    pose_deadline: float | None = None  # set while the goal waits for a fresh loc/pose (monotonic s)
    plan_phase: str = ""  # connecting | configuring | waiting
    plan_connect_deadline: float = 0.0
    plan_request_sent: float = 0.0  # when the last parameter-service request went out (monotonic s)
    plan_deadline: float = 0.0
    plan_last_heard: float = 0.0
    plan_started: float = 0.0
    plan_status: dict[str, str] | None = None
    plan_message: str = ""
    plan_segment: Segment | None = None
    segment: Segment | None = None
    control_token: int = 0
    control_start_sim: float = float("nan")
    control_end_ns: int = 0  # sim-time stamp at which the controller ended this motion's flight (0: not yet)
    last_feedback: Any = None
    monitor: motion.ToleranceMonitor | None = None
    replans: int = 0
    hazards: list[Any] = field(default_factory=list)  # keep-out boxes of the hazards seen during this motion
    wait_until: float = 0.0
    last_motion_feedback: float = 0.0
    values: dict[str, Any] = field(default_factory=dict)

    @property
    def plan_id(self) -> GoalId | None:
        """The plan goal in progress (the last one sent), None before the first."""
        return self.plan_ids[-1] if self.plan_ids else None


class ChoreographerNode(Node):
    """The stand-in choreographer (see the module docstring)."""

    def __init__(self, control: ControlInterface | None = None, *, context: Any = None,
                 parameter_overrides: Sequence[Parameter] | None = None, node_name: str = "choreographer") -> None:
        super().__init__(node_name, context=context,
                         parameter_overrides=list(parameter_overrides) if parameter_overrides else None)
        self.control = control
        self._lock = threading.RLock()
        for spec in motion.PARAMETERS.values():
            desc = ParameterDescriptor(name=spec.name, type=_KINDS[spec.kind], description=spec.description)
            if spec.kind == "double_array":
                p = self.declare_parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, desc)
                if p.type_ == Parameter.Type.NOT_SET:
                    self.set_parameters([Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, list(spec.default))])
            else:
                self.declare_parameter(spec.name, spec.default, desc)
        self._values = {name: self._plain(self.get_parameter(name).value) for name in motion.PARAMETERS}
        self._modes = flight_modes(load_environment(self._values["environment"]).name)
        for name, value in self._values.items():
            reason = motion.validate_parameter(name, value, self._modes)
            if reason:
                raise ValueError(f"invalid choreographer parameter: {reason}")
        self.zones = self._build_zones(self._values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self.planners: dict[str, PlannerClient] = {}
        self.state = MotionState.INITIALIZING
        self._motion: _Motion | None = None
        self._pose: tuple[np.ndarray, np.ndarray, float, int] | None = None  # p, q, received (monotonic), stamp ns
        # sim-time stamp at which the last flight ended: a pose stamped before it was taken in flight
        self._flown_until_ns = 0
        self._last_plan_stamp_ns = 0

        self._pub_result = self.create_publisher(DiagnosticStatus, "mob/motion/result", RELIABLE)
        self._pub_feedback = self.create_publisher(DiagnosticStatus, "mob/motion/feedback", RELIABLE)
        self._pub_state = self.create_publisher(DiagnosticStatus, "mob/state", LATCHED)
        self._pub_segment = self.create_publisher(Path, "mob/choreographer/segment", LATCHED)
        self._pub_zones = self.create_publisher(MarkerArray, ZONES_TOPIC, LATCHED)
        self.create_subscription(Path, "mob/motion/goal", self._on_goal, RELIABLE)
        self.create_subscription(Header, "mob/motion/cancel", self._on_cancel, RELIABLE)
        self.create_subscription(KeyValue, REGISTER_TOPIC, self._on_register, LATCHED_SUB)
        self.create_subscription(PointStamped, HAZARD_TOPIC, self._on_hazard, RELIABLE)
        # only the newest pose matters: a deep queue lets a busy executor judge a new goal (ALREADY_THERE,
        # the plan's start) against a pose from before the last flight (seen at 50x real time in bench/soak.py)
        self.create_subscription(PoseStamped, "loc/pose", self._on_pose, LATEST_POSE)
        self.create_timer(TICK_PERIOD_S, self._tick)
        self._publish_zones()
        self._set_state(MotionState.IDLE, "READY")

    # ------------------------------------------------------------------ parameters and zones

    @staticmethod
    def _plain(value: Any) -> Any:
        return list(value) if not isinstance(value, (bool, int, float, str)) and value is not None else value

    def _build_zones(self, values: dict[str, Any]) -> ZoneSet:
        zones = load_zones(values["zones_file"]) if values["zones_file"] else default_zones(values["environment"])
        extra = boxes_from_flat(values["keepout_boxes"])
        return zones.with_obstacles(extra) if extra else zones

    def zones_now(self) -> ZoneSet:
        """The zones, the virtual obstacles and the hazards of the motion in progress (what is validated)."""
        m = self._motion
        if m is None or not m.hazards:
            return self.zones
        return self.zones.with_obstacles(m.hazards, [f"hazard_{i}" for i in range(len(m.hazards))])

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        with self._lock:
            candidate = dict(self._values)
        candidate.update({p.name: self._plain(p.value) for p in params})
        for p in params:
            modes = flight_modes(candidate["environment"]) if p.name == "flight_mode" else None
            reason = motion.validate_parameter(p.name, self._plain(p.value), modes)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        if any(p.name in ("zones_file", "keepout_boxes", "environment") for p in params):
            try:
                self._build_zones(candidate)
            except (ProblemError, OSError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=f"zones: {exc}")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        with self._lock:
            self._values.update({p.name: self._plain(p.value) for p in params if p.name in motion.PARAMETERS})
            self._modes = flight_modes(load_environment(self._values["environment"]).name)
            if any(p.name in ("zones_file", "keepout_boxes", "environment") for p in params):
                self.zones = self._build_zones(self._values)
                self._publish_zones()

    def _publish_zones(self) -> None:
        stamp = self.get_clock().now().to_msg()
        z = self.zones
        hazards = self._motion.hazards if self._motion is not None else []
        names = {rc.NS_KEEPIN: z.keep_in_names, rc.NS_KEEPOUT: z.keep_out_names, rc.NS_OBSTACLE: z.obstacle_names,
                 rc.NS_HAZARD: [f"hazard_{i}" for i in range(len(hazards))]}
        self._pub_zones.publish(rc.zones_to_markers(z.keep_in, z.keep_out, stamp, obstacles=z.obstacles,
                                                    hazards=hazards, names=names))

    # ------------------------------------------------------------------ inputs

    def _on_register(self, msg: KeyValue) -> None:
        with self._lock:
            name = msg.key
            if not msg.value:
                if name in self.planners:
                    self.planners[name].registered = False
                    self.get_logger().info(f"planner '{name}' unregistered")
                return
            client = self.planners.get(name)
            if client is None:
                self.planners[name] = PlannerClient(self, name, msg.value)
                self.get_logger().info(f"planner '{name}' registered: {msg.value}")
            else:
                client.registered, client.description = True, msg.value

    def registered_planners(self) -> list[str]:
        """Names of the planners registered now."""
        with self._lock:
            return sorted(n for n, c in self.planners.items() if c.registered)

    def planner_ready(self, name: str) -> bool:
        """Whether planner ``name`` is registered and reachable."""
        with self._lock:
            c = self.planners.get(name)
            return c is not None and c.registered and c.ready()

    def _on_pose(self, msg: PoseStamped) -> None:
        p, q = rc.pose_arrays(msg.pose)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._lock:
            self._pose = (p, q, time.monotonic(), stamp_ns)
            m = self._motion
            if m is not None and m.pose_deadline is not None and stamp_ns >= self._flown_until_ns:
                m.pose_deadline = None
                self._begin_motion((p.copy(), q.copy()))

    def pose_received_at(self) -> float | None:
        """``time.monotonic()`` when the latest loc/pose arrived (None before the first)."""
        with self._lock:
            return None if self._pose is None else self._pose[2]

    def current_pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The latest loc/pose (position, orientation); None when it arrived over ``pose_timeout`` ago or was
        stamped before the last flight ended (taken while the robot still moved: a plan from it would start
        off the robot, and its first setpoints with it)."""
        with self._lock:
            if self._pose is None or time.monotonic() - self._pose[2] > self._values["pose_timeout"] \
                    or self._pose[3] < self._flown_until_ns:
                return None
            return self._pose[0].copy(), self._pose[1].copy()

    def _on_goal(self, msg: Path) -> None:
        goal_id = rc.goal_id_of(msg.header.stamp)
        with self._lock:
            if self.state not in (MotionState.IDLE, MotionState.STOPPED) or self._motion is not None:
                doing = (f"waiting for a robot pose for goal {self._motion.goal_id}"
                         if self._motion is not None and self._motion.pose_deadline is not None else self.state.name)
                self._reply(goal_id, MotionResponse.NOT_IN_WAITING_MODE,
                            f"the choreographer is {doing}; wait for the result or cancel the goal")
                return
            values = self._values
            mode = self._modes.get(values["flight_mode"])
            if mode is None:
                self._reply(goal_id, MotionResponse.INVALID_FLIGHT_MODE, f"unknown flight mode '{values['flight_mode']}'")
                return
            if not msg.poses:
                self._reply(goal_id, MotionResponse.UNEXPECTED_EMPTY_STATES, "the motion goal has no states")
                return
            frame = msg.header.frame_id
            if frame not in ("", "world"):
                self._reply(goal_id, MotionResponse.INVALID_REFERENCE_FRAME,
                            f"reference frame '{frame}' is not 'world' (no transforms are available)")
                return
            states = [rc.pose_arrays(ps.pose) for ps in msg.poses]
            self._motion = _Motion(goal_id, states, mode, time.monotonic())
            pose = self.current_pose()
            if pose is None:
                # A process that was not scheduled for a while (a full garbage collection, a loaded
                # machine) sees every pose as stale at first: loc/pose gets one more pose_timeout from
                # now (see _on_pose and _tick) before the goal is refused.
                self._motion.pose_deadline = time.monotonic() + values["pose_timeout"]
                return
            self._begin_motion(pose)

    def _begin_motion(self, pose: tuple[np.ndarray, np.ndarray]) -> None:
        """The accepted goal from ``pose``: ALREADY_THERE, or PLANNING."""
        m = self._motion
        assert m is not None
        values = self._values
        if all(motion.within_tolerance(pose[0], pose[1], p, q, values["tolerance_pos"], values["tolerance_att"])
               for p, q in m.states):
            self._motion = None
            self._reply(m.goal_id, MotionResponse.ALREADY_THERE, "Already on the requested setpoint")
            return
        self._start_plan(pose, MotionState.PLANNING)

    def _on_cancel(self, msg: Header) -> None:
        goal_id = rc.goal_id_of(msg.stamp)
        with self._lock:
            m = self._motion
            if m is None or m.goal_id != goal_id:
                self.get_logger().warning(f"cancel for goal {goal_id}: not the active goal")
                return
            self._cancel_plan()
            if self.control is not None and self.state is MotionState.CONTROLLING:
                self.control.stop()
            self._finish(MotionResponse.CANCELLED, "cancelled on request")

    def _on_hazard(self, msg: PointStamped) -> None:
        """Astrobee's transition [13]: a hazard while a segment is flown, with collision checking on, halts the
        robot; with replanning on it is replanned around (the hazard becomes a keep-out cube of ``hazard_size``
        for the rest of this motion), else the motion ends OBSTACLE_DETECTED. Ignored in any other state."""
        point = np.array([msg.point.x, msg.point.y, msg.point.z], float)
        frame = msg.header.frame_id
        with self._lock:
            m = self._motion
            if frame not in ("", "world") or not np.all(np.isfinite(point)):
                self.get_logger().warning(f"hazard ignored: frame '{frame}', point {point.tolist()}")
                return
            if m is None or self.state is not MotionState.CONTROLLING or not self._values["enable_collision_checking"]:
                return
            half = 0.5 * self._values["hazard_size"]
            m.hazards.append(Box.from_corners(point - half, point + half, "hazard"))
            where = np.round(point, 3).tolist()
            m.values["hazards"] = len(m.hazards)
            m.values["last_hazard"] = " ".join(f"{v:.4f}" for v in point)
            assert self.control is not None
            self.control.stop()
            if self._values["enable_replanning"] and m.replans < self._values["max_replanning_attempts"]:
                m.replans += 1
                m.wait_until = time.monotonic() + self._values["replanning_wait"]
                self._publish_zones()  # the planner plans the replan around it
                self._set_state(MotionState.HALTING, "OBSTACLE_DETECTED")
                self.get_logger().info(f"motion {m.goal_id}: hazard at {where}: halting to replan around it")
                return
            self._finish(MotionResponse.OBSTACLE_DETECTED, f"hazard detected at {where} (mob/mapper/hazard)")

    # ------------------------------------------------------------------ planning

    def _new_plan_id(self) -> GoalId:
        ns = max(self.get_clock().now().nanoseconds, self._last_plan_stamp_ns + 1)
        self._last_plan_stamp_ns = ns
        return GoalId(ns // 1_000_000_000, ns % 1_000_000_000)

    def _start_plan(self, pose: tuple[np.ndarray, np.ndarray], state: MotionState) -> None:
        m = self._motion
        assert m is not None
        name = self._values["planner"]
        client = self.planners.get(name)
        if client is None or not client.registered:
            self._finish(MotionResponse.PLAN_FAILED, f"planner '{name}' is not registered (registered: "
                         f"{', '.join(self.registered_planners()) or 'none'})")
            return
        limits, reason = motion.plan_limits(self._values, m.mode)
        if limits is None:
            self._finish(MotionResponse.PLAN_FAILED, reason)
            return
        m.planner = name
        m.plan_ids.append(self._new_plan_id())
        m.plan_phase = "connecting"
        m.plan_started = time.monotonic()
        m.plan_connect_deadline = m.plan_started + self._values["timeout_plan_connected"]
        m.plan_status, m.plan_segment, m.plan_message = None, None, ""
        m.values["plan_states"] = [pose, *m.states]
        m.values["plan_parameters"] = {**limits, **motion.planner_overrides(self._values)}
        self._set_state(state, "GOAL_MOVE" if state is MotionState.PLANNING else "REPLAN")
        self._advance_plan()

    def _advance_plan(self) -> None:
        """Connecting -> configuring once the planner is reachable (called from the tick too)."""
        m = self._motion
        if m is None or m.plan_phase != "connecting":
            return
        client = self.planners[m.planner]
        if not client.ready():
            return
        m.plan_phase = "configuring"
        self._configure(client)

    def _configure(self, client: PlannerClient) -> None:
        """Send (again, from the tick, while unanswered) the request of the configuring phase."""
        m = self._motion
        assert m is not None
        m.plan_request_sent = time.monotonic()
        plan_id = m.plan_id
        if client.declared is None:
            fut = client.list_params.call_async(ListParameters.Request())
            fut.add_done_callback(lambda f: self._on_listed(plan_id, client, f))
        else:
            self._push_parameters(client)

    def _on_listed(self, plan_id: GoalId | None, client: PlannerClient, fut: Any) -> None:
        with self._lock:
            m = self._motion
            if m is None or m.plan_id != plan_id or m.plan_phase != "configuring":
                return
            try:
                client.declared = set(fut.result().result.names)
            except Exception as exc:  # noqa: BLE001 - a failed service call is a plan failure
                self._plan_failed(f"listing the parameters of planner '{client.name}' failed: {exc!r}")
                return
            self._push_parameters(client)

    def _push_parameters(self, client: PlannerClient) -> None:
        m = self._motion
        assert m is not None and client.declared is not None
        wanted = m.values["plan_parameters"]
        push = {k: v for k, v in wanted.items() if k in client.declared}
        skipped = sorted(set(wanted) - set(push))
        m.values["pushed_parameters"] = ", ".join(f"{k}={v}" for k, v in push.items())
        if skipped:
            m.values["not_pushed"] = ", ".join(skipped)
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name=k, value=_param_value(v)) for k, v in push.items()]
        m.plan_request_sent = time.monotonic()
        plan_id = m.plan_id
        names = list(push)
        fut = client.set_params.call_async(req)
        fut.add_done_callback(lambda f: self._on_parameters_set(plan_id, client, names, f))

    def _on_parameters_set(self, plan_id: GoalId | None, client: PlannerClient, names: list[str], fut: Any) -> None:
        with self._lock:
            m = self._motion
            if m is None or m.plan_id != plan_id or m.plan_phase != "configuring":
                return
            try:
                results = fut.result().results
            except Exception as exc:  # noqa: BLE001 - a failed service call is a plan failure
                self._plan_failed(f"setting the parameters of planner '{client.name}' failed: {exc!r}")
                return
            for name, res in zip(names, results, strict=False):
                if not res.successful:
                    value = m.values["plan_parameters"][name]
                    self._plan_failed(f"planner '{client.name}' rejected {name} = {value}: {res.reason}")
                    return
            self._send_plan_goal(client)

    def _send_plan_goal(self, client: PlannerClient) -> None:
        m = self._motion
        assert m is not None and m.plan_id is not None
        stamp = rc.goal_stamp(m.plan_id)
        client.pub_goal.publish(rc.make_path(m.values["plan_states"], stamp, "world"))
        now = time.monotonic()
        m.plan_phase = "waiting"
        m.plan_last_heard = now
        m.plan_deadline = now + self._values["timeout_plan_deadline"]

    def _cancel_plan(self) -> None:
        m = self._motion
        if m is None or m.plan_id is None or m.plan_phase != "waiting":
            return
        client = self.planners.get(m.planner)
        if client is not None:
            client.pub_cancel.publish(rc.header(rc.goal_stamp(m.plan_id)))
        m.plan_phase = ""

    def _current_plan(self, name: str, stamp: Any) -> _Motion | None:
        m = self._motion
        if m is None or m.planner != name or m.plan_phase != "waiting" or m.plan_id != rc.goal_id_of(stamp):
            return None
        return m

    def _on_plan_feedback(self, name: str, msg: DiagnosticStatus) -> None:
        values = rc.status_values(msg)
        with self._lock:
            m = self._motion
            if m is None or m.plan_phase != "waiting" or m.planner != name or values.get("goal_id") != str(m.plan_id):
                return
            m.plan_last_heard = time.monotonic()
            fb = {"goal_id": str(m.goal_id), "state": self.state.name,
                  "perc_complete": values.get("perc_complete", "nan"),
                  "secs_remaining": values.get("secs_remaining", "nan")}
            fb.update({f"plan_{k}": v for k, v in values.items() if k not in ("goal_id",)})
        self._pub_feedback.publish(rc.make_status("mob/motion/feedback", 0, msg.message, fb, "choreographer"))

    def _on_plan_result(self, name: str, data: bytes) -> None:
        try:
            segment, stamp, _frame = rc.cdr_to_segment(data)
        except ValueError as exc:
            self.get_logger().warning(f"planner '{name}' published an unreadable segment: {exc}")
            return
        with self._lock:
            m = self._current_plan(name, stamp)
            if m is None:
                return
            m.plan_last_heard = time.monotonic()
            m.plan_segment = segment
            if m.plan_status is not None:
                self._plan_joined()

    def _on_plan_status(self, name: str, msg: DiagnosticStatus) -> None:
        values = rc.status_values(msg)
        with self._lock:
            m = self._motion
            if m is None or m.plan_phase != "waiting" or m.planner != name or values.get("goal_id") != str(m.plan_id):
                return
            m.plan_last_heard = time.monotonic()
            m.plan_status = values
            m.plan_message = msg.message
            try:
                code = int(values.get("response", ""))
            except ValueError:
                code = int(PlanResponse.NO_PATH_EXISTS)
            for key in ("scp_iterations", "qp_iterations", "solve_time_s", "initial_guess", "cost", "num_knots",
                        "horizon_s", "keep_out_zones", "restart"):
                if key in values:
                    m.values[f"plan_{key}"] = values[key]
            m.values["plan_response"] = code
            m.values["plan_response_name"] = values.get("response_name", "")
            m.values["plan_message"] = msg.message
            if code <= 0 or code == PlanResponse.CANCELLED:
                m.plan_phase = "answered"  # the planner is done with it: no cancel to send
                self._plan_failed(f"planner '{name}' answered {values.get('response_name', code)} ({code}): "
                                  f"{msg.message}")
                return
            self._plan_joined()

    def _plan_joined(self) -> None:
        """A successful status: done once its segment is here too (docs/ros_interface.md, "Joining a
        goal's status and its segment"). The segment is published before the status, on another topic,
        so it may arrive after it; a status naming ``segment_points`` (and every SUCCESS) waits for the
        segment with the plan's stamp, under the watchdog; the counts must agree."""
        m = self._motion
        assert m is not None and m.plan_status is not None
        named = m.plan_status.get("segment_points")
        if named is None and m.values.get("plan_response") == PlanResponse.ALREADY_THERE:
            self._plan_done()  # no segment comes with this answer
            return
        if m.plan_segment is None:
            return  # on its way
        if named is not None and named != str(len(m.plan_segment)):
            m.plan_phase = "answered"
            self._plan_failed(f"planner '{m.planner}' published a segment of {len(m.plan_segment)} points for "
                              f"goal {m.plan_id}, its status names {named}")
            return
        self._plan_done()

    def _plan_failed(self, message: str) -> None:
        m = self._motion
        assert m is not None
        self._cancel_plan()
        m.plan_phase = ""
        if self.state is MotionState.REPLANNING:
            if m.replans < self._values["max_replanning_attempts"]:
                m.replans += 1
                m.wait_until = time.monotonic() + self._values["replanning_wait"]
                m.values["last_replan_failure"] = message
                self._set_state(MotionState.REPLAN_WAIT, "PLAN_FAILED")
                return
            self._finish(MotionResponse.REPLAN_FAILED, f"replanning failed {m.replans} times; last: {message}")
            return
        self._finish(MotionResponse.PLAN_FAILED, message)

    def _plan_done(self) -> None:
        m = self._motion
        assert m is not None
        m.plan_phase = ""
        m.values["plan_wall_s"] = time.monotonic() - m.plan_started
        code = m.values.get("plan_response")
        if code == PlanResponse.ALREADY_THERE or m.plan_segment is None:
            self._finish(MotionResponse.ALREADY_THERE, f"planner '{m.planner}': {m.plan_message}")
            return
        segment = m.plan_segment
        m.values["segment_points"] = len(segment)
        m.values["segment_duration_s"] = segment.duration
        if self._values["enable_validation"]:
            verdict = check_segment(segment, self.zones_now(), self._values["robot_radius"], m.mode,
                                    self._values["enable_faceforward"], self._values["validation_rate"])
            m.values["validation"] = verdict.message
            if not verdict.ok:
                self._finish(verdict.code, verdict.message)
                return
        self._start_control(segment)

    # ------------------------------------------------------------------ control

    def _start_control(self, segment: Segment) -> None:
        m = self._motion
        assert m is not None
        if self.control is None:
            self._finish(MotionResponse.CONTROL_FAILED, "no controller is connected")
            return
        m.segment = segment
        m.control_token += 1
        token = m.control_token
        m.monitor = motion.ToleranceMonitor(m.mode, self._values["tolerance_max_time"])
        self._set_state(MotionState.CONTROLLING, "PLAN_SUCCESS")
        start_ns = self.control.execute(segment, lambda fb: self._on_control_feedback(token, fb),
                                        lambda done: self._on_control_done(token, done))
        m.values.setdefault("control_start_stamp", str(_stamp_id(start_ns)))
        m.values["segments_flown"] = int(m.values.get("segments_flown", 0)) + 1
        self._pub_segment.publish(rc.segment_to_path(segment, rc.ns_to_stamp(start_ns), "world", start_ns))

    def _on_control_feedback(self, token: int, fb: Any) -> None:
        with self._lock:
            m = self._motion
            if m is None or m.control_token != token or self.state is not MotionState.CONTROLLING:
                return
            m.last_feedback = fb
            if fb.start_ns and m.values.get("segments_flown") == 1:  # the start the controller reports
                m.values["control_start_stamp"] = str(_stamp_id(fb.start_ns))
            e = fb.errors
            m.values["max_error_position"] = max(float(m.values.get("max_error_position", 0.0)), e.position)
            m.values["max_error_attitude"] = max(float(m.values.get("max_error_attitude", 0.0)), e.attitude)
            assert m.monitor is not None
            violation = m.monitor.update(fb.sim_time, e.position, e.attitude, e.velocity, e.omega)
            if violation is None:
                return
            code, message = violation
            assert self.control is not None
            self.control.stop()
            if self._values["enable_replanning"] and m.replans < self._values["max_replanning_attempts"]:
                m.replans += 1
                m.values["last_violation"] = message
                m.wait_until = time.monotonic() + self._values["replanning_wait"]
                self._set_state(MotionState.HALTING, code.name)
                return
            self._finish(code, message)

    def _on_control_done(self, token: int, done: Any) -> None:
        with self._lock:
            m = self._motion
            if m is None or m.control_token != token or self.state is not MotionState.CONTROLLING:
                return
            err = done.errors
            if done.stamp_ns:
                m.control_end_ns = done.stamp_ns
            if err is not None:
                m.values["final_error_position"] = err.position
                m.values["final_error_attitude"] = err.attitude
            tol = m.mode.tolerance_pos_endpoint
            if err is not None and tol > 0 and err.position > tol:
                self._finish(MotionResponse.TOLERANCE_VIOLATION_POSITION_ENDPOINT,
                             f"endpoint position error {err.position:.4g} m above {tol:g} m")
                return
            self._finish(MotionResponse.SUCCESS, "Motion completed successfully")

    # ------------------------------------------------------------------ timers

    def _tick(self) -> None:
        with self._lock:
            m = self._motion
            if m is None:
                return
            now = time.monotonic()
            if m.pose_deadline is not None:
                if now > m.pose_deadline:
                    self._motion = None
                    self._reply(m.goal_id, MotionResponse.CANNOT_QUERY_ROBOT_POSE,
                                f"no robot pose on loc/pose within {self._values['pose_timeout']:g} s "
                                "before or after the goal")
            elif self.state in (MotionState.PLANNING, MotionState.REPLANNING):
                if m.plan_phase == "connecting":
                    self._advance_plan()
                elif m.plan_phase == "configuring" and now - m.plan_request_sent > SERVICE_RETRY_S:
                    self._configure(self.planners[m.planner])
                if m.plan_phase in ("connecting", "configuring") and now > m.plan_connect_deadline:
                    self._plan_failed(f"planner '{m.planner}' did not connect / accept its parameters within "
                                      f"{self._values['timeout_plan_connected']:g} s")
                elif m.plan_phase == "waiting" and now > m.plan_deadline:
                    self._plan_failed(f"plan deadline of {self._values['timeout_plan_deadline']:g} s exceeded "
                                      f"(planner '{m.planner}')")
                elif m.plan_phase == "waiting" and now - m.plan_last_heard > self._values["timeout_plan_response"]:
                    what = ("a status but no segment" if m.plan_status is not None
                            else "no feedback or result")
                    self._plan_failed(f"{what} from planner '{m.planner}' for "
                                      f"{self._values['timeout_plan_response']:g} s (watchdog)")
            elif self.state in (MotionState.HALTING, MotionState.REPLAN_WAIT) and now >= m.wait_until:
                pose = self.current_pose()
                if pose is None:  # as for a new goal: loc/pose gets pose_timeout more
                    if now > m.wait_until + self._values["pose_timeout"]:
                        self._finish(MotionResponse.CANNOT_QUERY_ROBOT_POSE, "no robot pose to replan from")
                    return
                self._start_plan(pose, MotionState.REPLANNING)
            elif self.state is MotionState.CONTROLLING and now - m.last_motion_feedback >= FEEDBACK_PERIOD_S:
                m.last_motion_feedback = now
                fb = m.last_feedback
                if fb is not None and m.segment is not None:
                    values = {"goal_id": str(m.goal_id), "state": self.state.name,
                              "perc_complete": 100.0 * fb.progress,
                              "secs_remaining": (1.0 - fb.progress) * m.segment.duration,
                              "error_position": fb.errors.position, "error_attitude": fb.errors.attitude}
                    self._pub_feedback.publish(rc.make_status("mob/motion/feedback", 0, "controlling", values,
                                                              "choreographer"))

    # ------------------------------------------------------------------ outputs

    def _set_state(self, state: MotionState, event: str) -> None:
        self.state = state
        values = {"state": int(state), "state_name": state.name, "fsm_event": event,
                  "goal_id": str(self._motion.goal_id) if self._motion else ""}
        self._pub_state.publish(rc.make_status("mob/state", 0, state.name, values, "choreographer"))

    def _reply(self, goal_id: GoalId, code: MotionResponse, message: str, values: dict[str, Any] | None = None) -> None:
        out = {"goal_id": str(goal_id), "response": int(code), "response_name": code.name, **(values or {})}
        self._pub_result.publish(rc.make_status("mob/motion/result", level_for(code), message, out, "choreographer"))
        text = f"motion {goal_id}: {code.name} ({int(code)}): {message}"
        if code > 0:  # rclpy requires one severity per call site
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def _finish(self, code: MotionResponse, message: str) -> None:
        m = self._motion
        assert m is not None
        self._cancel_plan()
        fb = m.last_feedback
        if "control_start_stamp" in m.values and not m.control_end_ns and fb is not None \
                and getattr(fb, "stamp_ns", 0):
            m.control_end_ns = fb.stamp_ns
        if m.control_end_ns:
            m.values["control_end_stamp"] = str(_stamp_id(m.control_end_ns))
            self._flown_until_ns = max(self._flown_until_ns, m.control_end_ns)
        values = {k: v for k, v in m.values.items() if k not in ("plan_states", "plan_parameters")}
        values.update({"planner": m.planner, "plan_goal_id": str(m.plan_id) if m.plan_id else "",
                       "plan_goal_ids": " ".join(str(gid) for gid in m.plan_ids),
                       "replan_attempts": m.replans, "duration_s": time.monotonic() - m.received,
                       "flight_mode": m.mode.name})
        self._motion = None
        if m.hazards:  # a motion's hazards end with it
            self._publish_zones()
        self._set_state(MotionState.STOPPED, code.name)
        self._reply(m.goal_id, code, message, values)

    @property
    def busy(self) -> bool:
        """Whether a motion goal is in progress."""
        with self._lock:
            return self._motion is not None
