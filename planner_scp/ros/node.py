"""The ``planner_scp`` ROS 2 node: Astrobee's planner interface over the GuSTO core.

Topics (relative to the node's namespace; see README "Topics" for the message layout):

==========================================  =======================================  ======================
``mob/planner/register``                    diagnostic_msgs/KeyValue, transient local  key ``scp`` + description
``mob/planner_scp/plan/goal``               nav_msgs/Path (subscribed)               poses[0] current, poses[-1] goal
``mob/planner_scp/plan/cancel``             std_msgs/Header (subscribed)             stamp = goal id to cancel
``mob/planner_scp/plan/feedback``           diagnostic_msgs/DiagnosticStatus         while solving, >= 2 Hz
``mob/planner_scp/plan/status``             diagnostic_msgs/DiagnosticStatus         exactly one per goal
``mob/planner_scp/plan/result``             trajectory_msgs/MultiDOFJointTrajectory  the segment, stamp = goal id
``mob/planner_scp/plan/initial_guess``      nav_msgs/Path                            the guess the solve started from
``mob/mapper/zones``                        visualization_msgs/MarkerArray (sub.)    keep-in / keep-out CUBEs
==========================================  =======================================  ======================

Status and segment: a segment (SUCCESS, or ALREADY_THERE's one-point hold) is published on
``plan/result`` before the goal's status, and the status names its point count (``segment_points``);
a client joins the two by goal id (docs/ros_interface.md, "Joining a goal's status and its segment").

Threading: subscriptions, the feedback timer and parameter callbacks run on whatever executor
spins the node; solving runs on the node's own worker thread, so cancel requests, new goals and
parameter changes are served while GuSTO works. A new goal preempts the running one (its status
PREEMPTED is published at once; the solver stops at its next SCP iteration and its output is
discarded). Parameters are validated on set (a bad value is rejected with the reason) and are
snapshotted per goal, so a change takes effect on the next plan.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from diagnostic_msgs.msg import KeyValue
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from planner_scp.core.errors import ProblemError
from planner_scp.core.result import IterationRecord
from planner_scp.core.segment import Segment
from planner_scp.files.environment import load_environment
from planner_scp.files.zones import zones_for
from planner_scp.ros import convert as rc
from planner_scp.ros.env import configure_node_environment
from planner_scp.ros.guess_policy import choose_initial_guess, preload_initial_guess
from planner_scp.ros.interface import (
    PLANNER_DESCRIPTION,
    PLANNER_NAME,
    REGISTER_TOPIC,
    ZONES_TOPIC,
    PlanResponse,
    level_for,
    plan_topic,
)
from planner_scp.ros.params import PARAMETERS, PlannerSettings, validate_parameter
from planner_scp.ros.qos import LATCHED, LATCHED_SUB, RELIABLE
from planner_scp.ros.requests import (
    PlanRequest,
    Zones,
    already_there,
    build_problem,
    check_request,
    response_for,
    segment_zone_violation,
    zones_from_file,
)

FEEDBACK_PERIOD_S = 0.5
#: how long destroy_node waits for subscribers to acknowledge the unregistration, s
UNREGISTER_ACK_TIMEOUT_S = 1.0
_PARAM_TYPES = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
                "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING}
#: CPython's GIL switch interval in a process that runs the planner (lowered, never raised, when a
#: PlannerNode starts; process-wide). A plan releases and re-takes the GIL hundreds of times (numpy
#: loops, SuperLU, OSQP calls); beside a busy Python thread (the one-process system's simulator) each
#: re-take can wait the default 5 ms, which multiplies a plan's wall time (docs/benchmarks.md,
#: ``bench/gil_contention.py``).
PLAN_SWITCH_INTERVAL_S = 2e-4


@dataclass(eq=False)
class _Job:
    """One goal from receipt to its single status message."""

    request: PlanRequest
    settings: PlannerSettings
    zones: Zones
    received: float  # perf_counter at receipt
    finished: bool = False
    stop_requested: bool = False
    started: float = 0.0  # perf_counter when GuSTO started (0: not yet)
    scp_iteration: int = 0
    qp_iterations: int = 0
    max_iterations: int = 0
    last_reason: str = ""
    trust_region: float = float("nan")
    penalty: float = float("nan")
    values: dict[str, Any] = field(default_factory=dict)


class PlannerNode(Node):
    """Astrobee-style planner ``scp`` over :func:`planner_scp.scp.gusto.plan` (see the module docstring)."""

    def __init__(self, node_name: str = f"planner_{PLANNER_NAME}", *, namespace: str | None = None,
                 context: Context | None = None,
                 parameter_overrides: Sequence[Parameter] | None = None, cli_args: Sequence[str] | None = None):
        super().__init__(node_name, namespace=namespace, context=context, cli_args=cli_args,
                         parameter_overrides=list(parameter_overrides) if parameter_overrides else None)
        self._lock = threading.Condition()
        self._pub_lock = threading.Lock()
        self._active: _Job | None = None
        self._pending: _Job | None = None
        self._closing = False
        for spec in PARAMETERS.values():
            self.declare_parameter(spec.name, spec.default, ParameterDescriptor(
                name=spec.name, type=_PARAM_TYPES[spec.kind], description=spec.description))
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        try:
            self._settings = PlannerSettings.from_parameters(values)
        except ProblemError as exc:
            raise ValueError(f"invalid planner_scp parameter: {exc.reason}") from None
        self._frame_id = load_environment(self._settings.environment).frame_id
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._zone_table = rc.ZoneTable(self._frame_id)
        self._zones = self._file_zones(self._settings)

        self._pub_register = self.create_publisher(KeyValue, REGISTER_TOPIC, LATCHED)
        self._pub_feedback = self.create_publisher(rc.DiagnosticStatus, plan_topic(PLANNER_NAME, "feedback"), RELIABLE)
        self._pub_status = self.create_publisher(rc.DiagnosticStatus, plan_topic(PLANNER_NAME, "status"), RELIABLE)
        self._pub_result = self.create_publisher(MultiDOFJointTrajectory, plan_topic(PLANNER_NAME, "result"), RELIABLE)
        self._pub_guess = self.create_publisher(Path, plan_topic(PLANNER_NAME, "initial_guess"), RELIABLE)
        self.create_subscription(Path, plan_topic(PLANNER_NAME, "goal"), self._on_goal, RELIABLE)
        self.create_subscription(Header, plan_topic(PLANNER_NAME, "cancel"), self._on_cancel, RELIABLE)
        self.create_subscription(MarkerArray, ZONES_TOPIC, self._on_zones, LATCHED_SUB)
        self.create_timer(FEEDBACK_PERIOD_S, self._on_feedback_timer)

        import planner_scp.scp.gusto  # noqa: F401 - load OSQP and the solver now, not on the first goal

        note = preload_initial_guess(self._settings.initial_guess, self._settings.model_path)  # and torch
        if note:
            self.get_logger().warning(note)

        if sys.getswitchinterval() > PLAN_SWITCH_INTERVAL_S:
            sys.setswitchinterval(PLAN_SWITCH_INTERVAL_S)
        self._worker = threading.Thread(target=self._run, name="planner_scp-worker", daemon=True)
        self._worker.start()
        self._pub_register.publish(KeyValue(key=PLANNER_NAME, value=PLANNER_DESCRIPTION))
        self.get_logger().info(f"planner '{PLANNER_NAME}' ready (environment {self._settings.environment}, "
                               f"N {self._settings.num_knots or 'from time_step_s'}, "
                               f"initial guess {self._settings.initial_guess})")

    # ------------------------------------------------------------------ parameters

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        reasons = [r for p in params if (r := validate_parameter(p.name, p.value))]
        if reasons:
            return SetParametersResult(successful=False, reason="; ".join(reasons))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        with self._lock:
            values = dict(self._settings.values)
            values.update({p.name: p.value for p in params if p.name in PARAMETERS})
            self._settings = PlannerSettings.from_parameters(values)
            self._frame_id = load_environment(self._settings.environment).frame_id
            if any(p.name in ("zones_file", "environment") for p in params):
                self._zones = self._file_zones(self._settings)

    @staticmethod
    def _file_zones(settings: PlannerSettings) -> Zones:
        """The zones of ``zones_file`` or of the environment (until zones arrive on mob/mapper/zones)."""
        return zones_from_file(zones_for(load_environment(settings.environment), settings.zones_file))

    @property
    def zones(self) -> Zones:
        """The keep-in / keep-out zones the next goal will be planned with."""
        with self._lock:
            return self._zones

    @property
    def settings(self) -> PlannerSettings:
        """The parameters the next goal will be planned with."""
        with self._lock:
            return self._settings

    # ------------------------------------------------------------------ topics in

    def _on_zones(self, msg: MarkerArray) -> None:
        zones = self._zone_table.apply(msg)
        for w in self._zone_table.warnings:
            self.get_logger().warning(w)
        with self._lock:
            self._zones = zones
        self.get_logger().info(f"zones: {len(zones.keep_in)} keep-in, {len(zones.keep_out)} keep-out")

    def _on_goal(self, msg: Path) -> None:
        received = time.perf_counter()
        request = rc.path_to_request(msg)
        preempted: list[_Job] = []
        with self._lock:
            job = _Job(request, self._settings, self._zones, received)
            for old in (self._pending, self._active):
                if old is not None and self._claim(old):
                    preempted.append(old)
            self._pending = job
            self._lock.notify_all()
        for old in preempted:
            self._publish_status(old, PlanResponse.PREEMPTED, f"preempted by goal {request.goal_id}")

    def _on_cancel(self, msg: Header) -> None:
        goal_id = rc.goal_id_of(msg.stamp)
        target = None
        with self._lock:
            for job in (self._pending, self._active):
                if job is not None and job.request.goal_id == goal_id and self._claim(job):
                    target = job
                    if job is self._pending:
                        self._pending = None
        if target is None:
            self.get_logger().warning(f"cancel for goal {goal_id}: no such goal is pending or running")
            return
        self._publish_status(target, PlanResponse.CANCELLED, "cancelled on request")

    def _claim(self, job: _Job) -> bool:
        """Mark ``job`` finished (caller holds the lock); False when someone else already did."""
        if job.finished:
            return False
        job.finished = True
        job.stop_requested = True
        return True

    # ------------------------------------------------------------------ worker

    def _run(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._closing:
                    self._lock.wait()
                if self._closing:
                    return
                job, self._pending = self._pending, None
                self._active = job
            try:
                self._solve(job)
            except Exception as exc:  # noqa: BLE001 - a bug must answer the goal, not kill the worker
                self.get_logger().error(f"goal {job.request.goal_id}: internal error\n{traceback.format_exc()}")
                with self._lock:
                    claimed = self._claim(job)
                if claimed:
                    self._publish_status(job, PlanResponse.NO_PATH_EXISTS, f"internal error: {exc!r}")
            finally:
                with self._lock:
                    if self._active is job:
                        self._active = None

    def _solve(self, job: _Job) -> None:
        from planner_scp.scp.gusto import plan

        settings, request = job.settings, job.request
        env = load_environment(settings.environment)
        rejection = check_request(request, env.frame_id)
        if rejection is None and already_there(request):
            last = request.poses[-1]
            self._finish(job, PlanResponse.ALREADY_THERE, "the goal is the current pose",
                         segment=Segment.hold(last.position, last.orientation))
            return
        if rejection is not None:
            self._finish(job, rejection.code, rejection.message)
            return
        try:
            problem = build_problem(request, settings, job.zones)
            config = settings.gusto_config()
        except ProblemError as exc:
            self._finish(job, PlanResponse.BAD_ARGUMENTS, str(exc))
            return
        guess, guess_kind, note = choose_initial_guess(problem, settings.initial_guess, settings.model_path)
        if note:
            self.get_logger().warning(f"goal {request.goal_id}: {note}")
        job.max_iterations = config.max_iterations
        job.started = time.perf_counter()
        job.values.update({"num_knots": problem.num_knots, "horizon_s": problem.horizon_s,
                           "initial_guess_requested": settings.initial_guess, "keep_out_zones": len(problem.obstacles),
                           "zone_keep_outs": len(problem.zone_keepouts)})
        if len(request.poses) > 2:
            job.values["ignored_waypoints"] = len(request.poses) - 2
        self._publish_feedback(job)
        result = plan(problem, config, initial_guess=guess,
                      callback=lambda rec: self._on_iteration(job, rec), should_stop=lambda: job.stop_requested)
        code, message = response_for(result)
        if code is PlanResponse.SUCCESS and result.trajectory is not None:
            result, why = self._keep_to_zones(job, problem, config, result)
            if why:
                code, message = PlanResponse.NO_PATH_EXISTS, why
        if note:
            message = f"{message} ({note})"
        job.values.update({
            "plan_status": result.status.value,
            "initial_guess": result.initial_guess if isinstance(guess, str) else guess_kind,
            "scp_iterations": result.scp_iterations, "qp_iterations": result.qp_iterations,
            "newton_steps": result.newton_steps, "solve_time_s": result.solve_time_s, "qp_time_s": result.qp_time_s,
            "newton_time_s": result.newton_time_s, "cost": result.cost,
        })
        if result.restart:
            job.values["restart"] = result.restart
        if result.coarse_knots:
            job.values["coarse_knots"] = result.coarse_knots
        segment = None
        if code is PlanResponse.SUCCESS and result.trajectory is not None:
            segment = Segment.from_trajectory(result.trajectory, problem.robot, settings.desired_rate)
        guess_traj = result.initial_trajectory
        guess_msg = None
        if guess_traj is not None:
            def guess_msg() -> Path:
                return rc.states_to_path(guess_traj.x, guess_traj.t, rc.goal_stamp(request.goal_id), env.frame_id)
        self._finish(job, code, message, segment=segment, guess=guess_msg)

    def _keep_to_zones(self, job: _Job, problem: Any, config: Any, result: Any) -> tuple[Any, str]:
        """Check the plan as the choreographer will (the zones, ``zone_inflation``); when it breaks a zone
        keep-out the first plan left out (only the ones near the move go in), plan once more, from this
        plan, with all of them. Returns the plan (iterations and times of both) and why it still fails ("")."""
        from planner_scp.scp.gusto import plan

        settings = job.settings

        def violation(res: Any) -> str | None:
            seg = Segment.from_trajectory(res.trajectory, problem.robot, settings.desired_rate)
            return segment_zone_violation(seg, job.zones, settings.zone_inflation)

        why = violation(result)
        if why is None:
            return result, ""
        full = build_problem(job.request, settings, job.zones, all_zone_keepouts=True)
        if len(full.zone_keepouts) > len(problem.zone_keepouts) and not job.stop_requested:
            job.values["zone_replan"] = why
            again = plan(full, config, initial_guess=result.trajectory,
                         callback=lambda rec: self._on_iteration(job, rec), should_stop=lambda: job.stop_requested)
            again.add_work(result)
            again.solve_time_s += result.solve_time_s
            again.coarse_knots = again.coarse_knots or result.coarse_knots
            again.initial_guess, again.initial_trajectory = result.initial_guess, result.initial_trajectory
            job.values["zone_keep_outs"] = len(full.zone_keepouts)
            if not again.solved:
                return again, (f"the plan broke the zones ({why}) and the plan with every zone keep-out "
                               f"failed: {again.message}")
            result, why = again, violation(again)
            if why is None:
                return result, ""
        return result, f"the plan breaks the zones: {why}"

    def _on_iteration(self, job: _Job, rec: IterationRecord) -> None:
        job.scp_iteration = rec.iteration
        job.qp_iterations += rec.qp_iterations
        job.last_reason = rec.reason
        job.trust_region = rec.trust_region
        job.penalty = rec.penalty
        if not job.finished:
            self._publish_feedback(job)

    def _finish(self, job: _Job, code: PlanResponse, message: str, segment: Segment | None = None,
                guess: Callable[[], Path] | None = None) -> None:
        """Publish result, status and then the initial guess, unless the goal was preempted/cancelled meanwhile."""
        with self._lock:
            if not self._claim(job):
                return
        stamp = rc.goal_stamp(job.request.goal_id)
        with self._pub_lock:
            if segment is not None:
                self._pub_result.publish(rc.segment_to_cdr(segment, stamp, self._frame_id))
                job.values["segment_points"] = len(segment)
                job.values["segment_duration_s"] = segment.duration
        self._publish_status(job, code, message)
        if guess is not None:  # for analysis only: after the answer, off the latency path
            with self._pub_lock:
                self._pub_guess.publish(guess())

    # ------------------------------------------------------------------ topics out

    def _publish_status(self, job: _Job, code: PlanResponse, message: str) -> None:
        values = {"goal_id": str(job.request.goal_id), "planner": PLANNER_NAME, "response": int(code),
                  "response_name": code.name, **job.values,
                  "node_time_s": time.perf_counter() - job.received}
        msg = rc.make_status(plan_topic(PLANNER_NAME, "status"), level_for(code), message, values, PLANNER_NAME)
        with self._pub_lock:
            self._pub_status.publish(msg)
        text = f"goal {job.request.goal_id}: {code.name} ({int(code)}): {message}"
        # rclpy requires one severity per call site: two calls, not a chosen method
        if code > 0:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def _publish_feedback(self, job: _Job) -> None:
        elapsed = time.perf_counter() - (job.started or job.received)
        max_time = job.settings.max_time
        max_it = max(job.max_iterations, 1)
        values = {
            "goal_id": str(job.request.goal_id), "planner": PLANNER_NAME, "state": "solving" if job.started else "setup",
            "scp_iteration": job.scp_iteration, "max_iterations": job.max_iterations,
            "qp_iterations": job.qp_iterations, "perc_complete": min(99.0, 100.0 * job.scp_iteration / max_it),
            "secs_remaining": max(0.0, max_time - elapsed) if max_time > 0 else float("nan"),
            "elapsed_s": elapsed, "last_step": job.last_reason, "trust_region": job.trust_region,
            "penalty": job.penalty,
        }
        msg = rc.make_status(plan_topic(PLANNER_NAME, "feedback"), 0,
                             f"SCP iteration {job.scp_iteration}/{job.max_iterations}", values, PLANNER_NAME)
        with self._pub_lock:
            self._pub_feedback.publish(msg)

    def _on_feedback_timer(self) -> None:
        with self._lock:
            job = self._active
        if job is not None and not job.finished:
            self._publish_feedback(job)

    # ------------------------------------------------------------------ lifecycle

    def destroy_node(self) -> None:
        """Stop the worker (the running plan stops at its next iteration), unregister, destroy."""
        with self._lock:
            self._closing = True
            for job in (self._active, self._pending):
                if job is not None:
                    self._claim(job)  # stop it, and let nothing be published for it any more
            self._lock.notify_all()
        self._worker.join(timeout=10.0)
        try:
            with self._pub_lock:
                self._pub_register.publish(KeyValue(key=PLANNER_NAME, value=""))
            # delivered before the participant goes: a subscriber that has not acknowledged it yet
            # would otherwise never see the unregistration
            self._pub_register.wait_for_all_acked(Duration(seconds=UNREGISTER_ACK_TIMEOUT_S))
        except Exception:  # noqa: BLE001, S110 - the context may already be shut down
            pass
        super().destroy_node()

    @property
    def busy(self) -> bool:
        """Whether a goal is being solved or waits for the worker."""
        with self._lock:
            return self._active is not None or self._pending is not None


def default_params_args(argv: Sequence[str]) -> list[str]:
    """``argv`` with the shipped ``config/planner_scp.yaml`` loaded first (the user's --params-file wins)."""
    from planner_scp.files.resources import config_dir

    try:
        path = config_dir() / "planner_scp.yaml"
    except FileNotFoundError:
        return list(argv)
    if not path.is_file():
        return list(argv)
    return [argv[0] if argv else "planner_scp", "--ros-args", "--params-file", str(path), "--", *argv[1:]]


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run planner_scp planner_scp [--ros-args ...]``: run the node until Ctrl-C."""
    argv = list(sys.argv if argv is None else argv)
    ros_env = configure_node_environment()  # the user's ROS_DOMAIN_ID (0 when unset), RMW and discovery
    # SIGINT / SIGTERM handled here, not by rclpy: rclpy's handler shuts the context down first, and a
    # node destroyed after that cannot publish its unregistration any more
    rclpy.init(args=default_params_args(argv), domain_id=ros_env.domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = PlannerNode()
    except ValueError as exc:
        print(f"planner_scp: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    node.get_logger().info(ros_env.describe())
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()  # unregisters while the context is up
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
