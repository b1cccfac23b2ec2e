"""Node ``simulator``: the 6-DOF simulator of :mod:`choreographer_sim.simulator` on Astrobee's GNC topics.

Published (all stamped with *sim time*, see below):

=====================  ==============================  =============================================
``loc/pose``           geometry_msgs/PoseStamped       estimated pose (not published while "lost")
``loc/twist``          geometry_msgs/TwistStamped      estimated velocity (world) and rate (body)
``loc/truth/pose``     geometry_msgs/PoseStamped       true pose
``loc/truth/twist``    geometry_msgs/TwistStamped      true velocity / rate
``gnc/ekf``            nav_msgs/Odometry               estimate with covariance (frame world, child
                                                       body, twist in body axes); confidence lost
                                                       shows as a 1e2 m^2 position variance
``gnc/ctl/command``    geometry_msgs/WrenchStamped     commanded force and torque, body frame
``gnc/ctl/segment``    trajectory_msgs/                the segment being flown (transient local),
                       MultiDOFJointTrajectory         stamp = its start in sim time
``/clock``             rosgraph_msgs/Clock             sim time, at ``clock_rate_hz`` of sim time
=====================  ==============================  =============================================

Time. The plant steps at ``rate_hz`` (62.5 Hz) of sim time; a 100 Hz wall timer advances sim time
by ``real_time_factor`` x the wall time elapsed (several steps per tick when faster than real
time; if the machine cannot keep up, sim time slips rather than jumping). Sim time starts at the
wall time of node start, so at factor 1 stamps agree with wall clocks; faster runs stamp into the
future. The other nodes keep the wall clock (``use_sim_time`` false): planning deadlines are wall
time, tracking-tolerance durations are sim time (from the control feedback). Telemetry is
published at ``telemetry_rate_hz`` of sim time.

Control interface (in process, used by the choreographer): :meth:`SimulatorNode.execute` starts a
segment and calls back with :class:`ControlFeedback` every control step and once with
:class:`ControlDone`; :meth:`stop` holds the current pose; :meth:`idle` removes all wrench.
Parameters are read at start-up, except :data:`RECONFIGURABLE` (noise, drift, lost-confidence
regions, real-time factor), which take effect at once (fault injection during a run).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

from choreographer_sim.simulator import (
    ControllerGains,
    LocalizationConfig,
    Mode,
    Simulator,
    StepOutput,
    TrackingErrors,
)
from choreographer_sim.zones import boxes_from_flat
from planner_scp.core.errors import ProblemError
from planner_scp.core.quaternion import conjugate, rotate
from planner_scp.core.segment import Segment, Setpoint
from planner_scp.files.environment import load_environment
from planner_scp.ros import convert as rc
from planner_scp.ros.qos import LATCHED

TICK_PERIOD_S = 0.01
TELEMETRY = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                       history=HistoryPolicy.KEEP_LAST)
MAX_STEPS_PER_TICK = 200
#: Parameters that take effect at run time (fault injection, speed-up); the others are read at start-up.
RECONFIGURABLE = ("real_time_factor", "force_noise_std", "torque_noise_std", "drift_rate", "position_noise",
                  "attitude_noise", "lost_regions", "lost_drift_rate")


@dataclass(frozen=True)
class ControlFeedback:
    """One control step of the segment in execution: progress, tracking errors, reference."""
    sim_time: float
    progress: float  # fraction of the segment duration elapsed
    errors: TrackingErrors
    reference: Setpoint | None
    stamp_ns: int = 0  # sim time as a stamp (ns), the time base of every message the simulator stamps
    start_ns: int = 0  # the segment's start, same base


@dataclass(frozen=True)
class ControlDone:
    """The segment ended (its last setpoint is held from now on): final errors and estimated pose."""
    sim_time: float
    errors: TrackingErrors | None
    position: np.ndarray  # estimated position at the end
    orientation: np.ndarray
    stamp_ns: int = 0  # sim time as a stamp (ns)


_PARAMS: dict[str, tuple[Any, str]] = {
    "environment": ("iss", "robot model: iss | granite | environment YAML"),
    "initial_position": ([10.9, -7.0, 4.9], "start position, m (world)"),
    "initial_orientation": ([0.0, 0.0, 0.0, 1.0], "start attitude, quaternion x y z w"),
    "rate_hz": (62.5, "control / integration rate, Hz of sim time"),
    "real_time_factor": (1.0, "sim seconds per wall second"),
    "telemetry_rate_hz": (62.5, "loc/*, gnc/* publication rate, Hz of sim time"),
    "force_noise_std": (0.0, "white force disturbance per axis, N"),
    "torque_noise_std": (0.0, "white torque disturbance per axis, N m"),
    "drift_rate": (0.0, "localization random-walk drift, m / sqrt(s)"),
    "position_noise": (0.0, "localization white position noise, m"),
    "attitude_noise": (0.0, "localization white attitude noise, rad"),
    "lost_regions": (None, "boxes (6 numbers each) where localization is lost"),
    "lost_drift_rate": (0.01, "estimate drift while lost, m/s"),
    "seed": (0, "random seed"),
    "publish_clock": (True, "publish sim time on /clock"),
    "clock_rate_hz": (10.0, "/clock publication rate, Hz of sim time (each message the sim time of one step)"),
}
#: each parameter's default (the flight's rates among them), for callers that choose other values
PARAMETER_DEFAULTS: dict[str, Any] = {name: default for name, (default, _) in _PARAMS.items()}


class SimulatorNode(Node):
    """Plant + controller + localization on ROS topics (see the module docstring)."""

    def __init__(self, *, context: Any = None, parameter_overrides: Sequence[Parameter] | None = None,
                 node_name: str = "simulator") -> None:
        super().__init__(node_name, context=context,
                         parameter_overrides=list(parameter_overrides) if parameter_overrides else None)
        for name, (default, desc) in _PARAMS.items():
            descriptor = ParameterDescriptor(description=desc, read_only=name not in RECONFIGURABLE)
            if default is None:  # an empty list would be typed BYTE_ARRAY: declare the type, unset = []
                self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, descriptor)
            else:
                self.declare_parameter(name, default, descriptor)
        g = {name: (self.get_parameter(name).value if self.has_parameter(name) and
                    self.get_parameter_types([name])[0] != Parameter.Type.NOT_SET else [])
             for name in _PARAMS}
        env = load_environment(g["environment"])
        self.robot = env.robot
        x0 = np.zeros(13)
        x0[0:3] = list(g["initial_position"])
        x0[6:10] = list(g["initial_orientation"])
        self.real_time_factor = float(g["real_time_factor"])
        if not self.real_time_factor > 0:
            raise ValueError(f"real_time_factor must be positive, got {self.real_time_factor}")
        loc = LocalizationConfig(drift_rate=g["drift_rate"], position_noise=g["position_noise"],
                                 attitude_noise=g["attitude_noise"],
                                 lost_regions=tuple(boxes_from_flat(list(g["lost_regions"]), "lost_regions")),
                                 lost_drift_rate=g["lost_drift_rate"])
        self.sim = Simulator(self.robot, x0, rate_hz=g["rate_hz"], gains=ControllerGains(), localization=loc,
                             force_noise_std=g["force_noise_std"], torque_noise_std=g["torque_noise_std"],
                             seed=int(g["seed"]))
        self.frame_id = env.frame_id
        self._telemetry_period = 1.0 / float(g["telemetry_rate_hz"])
        self._next_telemetry = 0.0
        self._publish_clock = bool(g["publish_clock"])
        self._clock_period = 1.0 / float(g["clock_rate_hz"])
        self._next_clock = 0.0
        self._lock = threading.RLock()
        self._epoch_ns = time.time_ns()
        self._wall0 = time.monotonic()
        self._sim0 = 0.0
        self._on_feedback: Callable[[ControlFeedback], None] | None = None
        self._on_done: Callable[[ControlDone], None] | None = None
        self._token = 0
        self._segment_start_ns = 0
        self.last_output: StepOutput | None = None

        # deep histories: faster than real time, one tick publishes bursts that a busy subscriber
        # (the recorder) must not lose
        self._pub_pose = self.create_publisher(PoseStamped, "loc/pose", TELEMETRY)
        self._pub_twist = self.create_publisher(TwistStamped, "loc/twist", TELEMETRY)
        self._pub_truth = self.create_publisher(PoseStamped, "loc/truth/pose", TELEMETRY)
        self._pub_truth_twist = self.create_publisher(TwistStamped, "loc/truth/twist", TELEMETRY)
        self._pub_ekf = self.create_publisher(Odometry, "gnc/ekf", TELEMETRY)
        self._pub_cmd = self.create_publisher(WrenchStamped, "gnc/ctl/command", TELEMETRY)
        self._pub_segment = self.create_publisher(MultiDOFJointTrajectory, "gnc/ctl/segment", LATCHED)
        self._pub_clock = self.create_publisher(Clock, "/clock", TELEMETRY) if self._publish_clock else None
        # the step timer in a group of its own: faster than real time it is always due, and in the node's
        # default (mutually exclusive) group it would starve the parameter services and subscriptions
        self.create_timer(TICK_PERIOD_S, self._tick, callback_group=MutuallyExclusiveCallbackGroup())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

    # ------------------------------------------------------------------ run-time reconfiguration

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "lost_regions":
                try:
                    boxes_from_flat(list(p.value), "lost_regions")
                except ProblemError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            elif p.name == "real_time_factor" and not p.value > 0:
                return SetParametersResult(successful=False, reason=f"real_time_factor must be positive, got {p.value}")
            elif p.name in RECONFIGURABLE and not (math.isfinite(p.value) and p.value >= 0):
                return SetParametersResult(successful=False, reason=f"{p.name} must be finite and >= 0, got {p.value}")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        with self._lock:
            loc = self.sim.loc.config
            for p in params:
                if p.name == "lost_regions":
                    loc = replace(loc, lost_regions=tuple(boxes_from_flat(list(p.value), "lost_regions")))
                elif p.name in ("drift_rate", "position_noise", "attitude_noise", "lost_drift_rate"):
                    loc = replace(loc, **{p.name: float(p.value)})
                elif p.name in ("force_noise_std", "torque_noise_std"):
                    setattr(self.sim, p.name, float(p.value))
                elif p.name == "real_time_factor":
                    self._sim0, self._wall0 = self.sim.t, time.monotonic()  # no jump in sim time
                    self.real_time_factor = float(p.value)
            self.sim.loc.config = loc

    # ------------------------------------------------------------------ control interface

    def sim_stamp_ns(self, t: float | None = None) -> int:
        """Stamp (ns) of sim time ``t`` (default: now)."""
        return self._epoch_ns + round((self.sim.t if t is None else t) * 1e9)

    def execute(self, segment: Segment, on_feedback: Callable[[ControlFeedback], None] | None = None,
                on_done: Callable[[ControlDone], None] | None = None) -> int:
        """Fly ``segment`` from now; returns its start stamp (ns, sim time)."""
        with self._lock:
            start = self.sim.execute(segment)
            self._segment_start_ns = self.sim_stamp_ns(start)
            self._token += 1
            self._on_feedback, self._on_done = on_feedback, on_done
            stamp = rc.ns_to_stamp(self.sim_stamp_ns(start))
        self._pub_segment.publish(rc.segment_to_cdr(segment, stamp, self.frame_id))
        return self.sim_stamp_ns(start)

    def stop(self) -> None:
        """Hold the current estimated pose (cancels the segment without a done callback)."""
        with self._lock:
            self.sim.stop()
            self._on_feedback = self._on_done = None

    def idle(self) -> None:
        """Remove all wrench (Astrobee's IDLE); cancels the segment without a done call."""
        with self._lock:
            self.sim.idle()
            self._on_feedback = self._on_done = None

    @property
    def mode(self) -> Mode:
        """The controller mode (idle, stop, nominal)."""
        with self._lock:
            return self.sim.mode

    def truth(self) -> np.ndarray:
        """The true state (13) now."""
        with self._lock:
            return self.sim.x.copy()

    def reset(self, position: Sequence[float], orientation: Sequence[float]) -> None:
        """Teleport the robot to rest at a pose (for tests and mission set-up)."""
        with self._lock:
            x = np.zeros(13)
            x[0:3] = position
            x[6:10] = np.asarray(orientation, float) / np.linalg.norm(orientation)
            self.sim.x = x
            self.sim.loc.bias[:] = 0.0
            self.sim.estimate = self.sim.loc.update(x, 0.0)
            self.sim.stop()
            self._on_feedback = self._on_done = None

    # ------------------------------------------------------------------ stepping

    def _tick(self) -> None:
        events: list[tuple[Callable, Any]] = []
        telemetry: list[StepOutput] = []
        clocks: list[float] = []
        with self._lock:
            target = self._sim0 + (time.monotonic() - self._wall0) * self.real_time_factor
            steps = int((target - self.sim.t) / self.sim.dt)
            if steps > MAX_STEPS_PER_TICK:  # cannot keep up: slip sim time instead of bursting
                steps = MAX_STEPS_PER_TICK
                self._sim0 = self.sim.t + steps * self.sim.dt
                self._wall0 = time.monotonic()
            for _ in range(max(0, steps)):
                out = self.sim.step()
                self.last_output = out
                if out.errors is not None and out.reference is not None and self._on_feedback is not None \
                        and (out.segment_done or self.sim.mode is Mode.NOMINAL):
                    events.append((self._on_feedback, ControlFeedback(out.t, out.segment_progress, out.errors,
                                                                      out.reference, self.sim_stamp_ns(out.t),
                                                                      self._segment_start_ns)))
                if out.segment_done and self._on_done is not None:
                    events.append((self._on_done, ControlDone(out.t, out.errors, out.estimate.position.copy(),
                                                              out.estimate.orientation.copy(),
                                                              self.sim_stamp_ns(out.t))))
                    self._on_feedback = self._on_done = None
                if out.t + 1e-9 >= self._next_clock:
                    clocks.append(out.t)
                    self._next_clock = max(self._next_clock + self._clock_period, out.t + 0.5 * self._clock_period)
                if out.t + 1e-9 >= self._next_telemetry:
                    telemetry.append(out)
                    # keep the phase: the average rate is telemetry_rate_hz even when it does not divide rate_hz
                    self._next_telemetry = max(self._next_telemetry + self._telemetry_period,
                                               out.t + 0.5 * self._telemetry_period)
        for out in telemetry:
            self._publish(out)
        if self._pub_clock is not None:  # at clock_rate_hz of sim time, however many steps this tick made
            for t in clocks:
                self._pub_clock.publish(Clock(clock=rc.ns_to_stamp(self.sim_stamp_ns(t))))
        for callback, arg in events:
            callback(arg)

    def _publish(self, out: StepOutput) -> None:
        stamp = rc.ns_to_stamp(self.sim_stamp_ns(out.t))
        est, x = out.estimate, out.truth
        if est.confidence < 2:
            self._pub_pose.publish(self._pose(stamp, est.position, est.orientation))
        self._pub_twist.publish(self._twist(stamp, est.velocity, est.omega))
        self._pub_truth.publish(self._pose(stamp, x[0:3], x[6:10]))
        self._pub_truth_twist.publish(self._twist(stamp, x[3:6], x[10:13]))
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = self.frame_id
        odom.child_frame_id = "body"
        odom.pose.pose = rc.pose_msg(est.position, est.orientation)
        var_p = 1e2 if est.confidence >= 2 else max(est.position_std ** 2, 1e-8)
        var_a = max(est.attitude_std ** 2, 1e-8)
        odom.pose.covariance = [0.0] * 36
        for i in range(3):
            odom.pose.covariance[7 * i] = var_p
            odom.pose.covariance[7 * (i + 3)] = var_a
        v_body = rotate(conjugate(est.orientation), est.velocity)
        odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = (float(v) for v in v_body)
        odom.twist.twist.angular.x, odom.twist.twist.angular.y, odom.twist.twist.angular.z = (float(v) for v in
                                                                                               est.omega)
        self._pub_ekf.publish(odom)
        cmd = WrenchStamped()
        cmd.header.stamp = stamp
        cmd.header.frame_id = "body"
        f_body = rotate(conjugate(x[6:10]), out.force_world)
        cmd.wrench.force.x, cmd.wrench.force.y, cmd.wrench.force.z = (float(v) for v in f_body)
        cmd.wrench.torque.x, cmd.wrench.torque.y, cmd.wrench.torque.z = (float(v) for v in out.moment_body)
        self._pub_cmd.publish(cmd)

    def _pose(self, stamp: Any, p: np.ndarray, q: np.ndarray) -> PoseStamped:
        msg = PoseStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        msg.pose = rc.pose_msg(p, q)
        return msg

    def _twist(self, stamp: Any, v: np.ndarray, w: np.ndarray) -> TwistStamped:
        msg = TwistStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(a) for a in v)
        msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (float(a) for a in w)
        return msg


__all__ = ["ControlDone", "ControlFeedback", "SimulatorNode"]
