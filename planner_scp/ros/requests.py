"""Plan requests without ROS: the checks the node applies to a goal, the problem it builds from it, and
the response code of a finished plan.

* :func:`check_request`: a plan request (``nav_msgs/Path``: poses[0] = current pose,
  poses[-1] = goal) -> the Astrobee Plan response code and a message when it is malformed.
* :class:`Zones`: the zones a plan avoids; :func:`build_problem`: request + settings + zones ->
  :class:`~planner_scp.core.problem.PlanProblem`.
* :func:`response_for`: the core's :class:`~planner_scp.core.result.PlanStatus` -> Plan response code.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from planner_scp.core.errors import QUATERNION_NORM_TOLERANCE, ProblemError
from planner_scp.core.problem import MAX_OBSTACLES, Box, Limits, PlanProblem, State
from planner_scp.core.quaternion import angle_between
from planner_scp.core.result import PlanResult, PlanStatus
from planner_scp.core.segment import Segment
from planner_scp.files.environment import load_environment
from planner_scp.files.zones import ZoneFile
from planner_scp.ros.interface import GoalId, PlanResponse
from planner_scp.ros.params import PlannerSettings
from planner_scp.ros.zones import PlanningZones, check_positions, planning_zones, resample_times

#: Moves smaller than this (both) are answered ALREADY_THERE without solving.
ALREADY_THERE_POSITION_M = 1e-3
ALREADY_THERE_ATTITUDE_RAD = 1e-3


@dataclass(frozen=True)
class PoseIn:
    """One requested pose as received (not yet validated)."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    frame_id: str = ""


@dataclass(frozen=True)
class PlanRequest:
    """A plan request as received: goal id, frame, poses (poses[0] = current pose, poses[-1] = goal)."""
    goal_id: GoalId
    frame_id: str
    poses: tuple[PoseIn, ...]


@dataclass(frozen=True)
class Rejection:
    """A request answered without planning: response code and message."""

    code: PlanResponse
    message: str


def check_request(request: PlanRequest, expected_frame: str = "world") -> Rejection | None:
    """Malformed-goal checks, in the order a user would want them reported.

    Fewer than two poses -> NOT_ENOUGH_STATES; wrong frame, non-finite numbers or a quaternion whose
    norm is off by more than ``QUATERNION_NORM_TOLERANCE`` -> BAD_ARGUMENTS, naming the pose.
    """
    n = len(request.poses)
    if n < 2:
        return Rejection(PlanResponse.NOT_ENOUGH_STATES,
                         f"a plan request needs at least 2 poses (current pose, goal), got {n}")
    if request.frame_id != expected_frame:
        return Rejection(PlanResponse.BAD_ARGUMENTS,
                         f"path frame_id is '{request.frame_id}', expected '{expected_frame}'")
    for i, pose in enumerate(request.poses):
        if pose.frame_id not in ("", expected_frame):
            return Rejection(PlanResponse.BAD_ARGUMENTS,
                             f"poses[{i}] frame_id is '{pose.frame_id}', expected '{expected_frame}' or empty")
        p = np.asarray(pose.position, dtype=float)
        q = np.asarray(pose.orientation, dtype=float)
        if not np.all(np.isfinite(p)):
            return Rejection(PlanResponse.BAD_ARGUMENTS, f"poses[{i}].position is not finite: {p.tolist()}")
        if not np.all(np.isfinite(q)):
            return Rejection(PlanResponse.BAD_ARGUMENTS, f"poses[{i}].orientation is not finite: {q.tolist()}")
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            return Rejection(PlanResponse.BAD_ARGUMENTS,
                             f"poses[{i}].orientation must be a unit quaternion [x, y, z, w], got norm {norm:.6g}")
    return None


def already_there(request: PlanRequest) -> bool:
    """Whether the goal equals the current pose (then no plan is needed)."""
    a, b = request.poses[0], request.poses[-1]
    dp = float(np.linalg.norm(np.subtract(b.position, a.position)))
    da = float(angle_between(np.asarray(a.orientation, float), np.asarray(b.orientation, float)))
    return dp <= ALREADY_THERE_POSITION_M and da <= ALREADY_THERE_ATTITUDE_RAD


@dataclass(frozen=True)
class Zones:
    """The zones a plan avoids, as received on ``mob/mapper/zones`` (or loaded from a zone file).

    ``keep_in`` (their union) and ``keep_out`` are Astrobee's static zones; ``obstacles`` are the
    virtual obstacles and hazards (marker namespaces ``obstacle`` / ``hazard``): a plan avoids both
    kinds alike, but only ``obstacles`` are the "obstacle" a learned guess is told about.
    """

    keep_in: tuple[Box, ...] = ()
    keep_out: tuple[Box, ...] = ()
    obstacles: tuple[Box, ...] = ()
    keep_out_names: tuple[str, ...] = ()
    obstacle_names: tuple[str, ...] = ()

    def planning(self, start: np.ndarray, goal: np.ndarray, settings: PlannerSettings,
                 default_keep_in: Box) -> PlanningZones:
        """The convex keep-in box and the zone keep-outs of one plan (:func:`planner_scp.ros.zones.planning_zones`);
        without keep-in zones the keep-in is ``default_keep_in`` (the environment's)."""
        return planning_zones(self.keep_in or (default_keep_in,), self.keep_out, start, goal, settings.zone_inflation,
                              settings.robot_radius, settings.robot_radius + settings.clearance,
                              keep_out_names=self.keep_out_names)

    def violation(self, points: np.ndarray, inflation: float) -> str | None:
        """Why the robot sphere inflated to ``inflation`` at ``points`` breaks a zone (None: it does not)."""
        names = self.keep_out_names + self.obstacle_names
        boxes = self.keep_out + self.obstacles
        names = names if len(names) == len(boxes) else ()
        v = check_positions(points, self.keep_in, boxes, inflation, names)
        if v is None:
            return None
        where = np.round(np.asarray(points, float).reshape(-1, 3)[v.index], 3).tolist()
        if v.kind == "keep_out":
            return f"{where} is {v.distance:.3f} m from keep-out zone '{v.name}' (inflation {inflation:g} m)"
        return f"the robot sphere (inflation {inflation:g} m) around {where} leaves the keep-in zones"


def zones_from_file(zone_file: ZoneFile) -> Zones:
    """The :class:`Zones` of a zone file (no obstacles)."""
    return Zones(zone_file.keep_in, zone_file.keep_out, (), zone_file.keep_out_names)


def build_problem(request: PlanRequest, settings: PlannerSettings, zones: Zones,
                  planning: PlanningZones | None = None, all_zone_keepouts: bool = False) -> PlanProblem:
    """The planning problem for a checked request (raises ProblemError naming the field).

    Start = poses[0] at rest, goal = poses[-1] at rest; intermediate poses are not visited (as in
    the flight planner). Keep-in: the convex box of :meth:`Zones.planning` (the environment's
    keep-in when there are no keep-in zones); keep-outs: the virtual obstacles (``obstacles``, seen by
    the learned guesses) and the zone keep-outs near the move (``zone_keepouts``: Astrobee's keep-out
    zones and the notches of the keep-in union), all of them with ``all_zone_keepouts``. A start or
    goal that breaks the zones (inflated by ``zone_inflation``) is refused, naming the zone.
    """
    env = load_environment(settings.environment)
    first, last = request.poses[0], request.poses[-1]
    p0, p1 = np.asarray(first.position, float), np.asarray(last.position, float)
    if zones.keep_in or zones.keep_out:
        static = Zones(zones.keep_in or (env.keep_in,), zones.keep_out, (), zones.keep_out_names)
        for label, p in (("start", p0), ("goal", p1)):
            why = static.violation(p, settings.zone_inflation)
            if why:
                raise ProblemError(f"{label}.position", f"the {label} breaks the zones: {why}")
    planning = planning if planning is not None else zones.planning(p0, p1, settings, env.keep_in)
    env = replace(env, keep_in=planning.keep_in)
    zone_keepouts = planning.all_keep_outs if all_zone_keepouts else planning.keep_outs
    count = len(zones.obstacles) + len(planning.all_keep_outs)
    if count > MAX_OBSTACLES:
        raise ProblemError("zones", f"{count} keep-out zones around the move; at most {MAX_OBSTACLES} are supported")
    start = State(position=p0, orientation=np.asarray(first.orientation, float) / np.linalg.norm(first.orientation))
    goal = State(position=p1, orientation=np.asarray(last.orientation, float) / np.linalg.norm(last.orientation))
    limits = Limits.from_flight_mode(env.robot, settings.desired_vel, settings.desired_accel,
                                     settings.desired_omega, settings.desired_alpha)
    horizon = settings.horizon_s if settings.horizon_rule == "fixed" else None
    num_knots = settings.num_knots or None
    time_step = settings.time_step_s if not settings.num_knots else None
    try:
        return PlanProblem.create(env, start, goal, list(zones.obstacles), limits=limits, horizon_s=horizon,
                                  num_knots=num_knots, time_step_s=time_step, robot_radius=settings.robot_radius,
                                  clearance=settings.clearance, name=f"goal {request.goal_id}",
                                  goal_position_tolerance=settings.goal_tolerance_pos,
                                  goal_attitude_tolerance=settings.goal_tolerance_att,
                                  horizon_margin=settings.horizon_margin, zone_keepouts=zone_keepouts)
    except ProblemError as exc:
        if exc.field == "num_knots" and time_step is not None:
            raise ProblemError("time_step_s", f"{exc.reason} (N = ceil(horizon / time_step_s); "
                               f"raise time_step_s or set num_knots)") from None
        raise


def segment_zone_violation(segment: Segment, zones: Zones, inflation: float) -> str | None:
    """The choreographer's zone check of a segment (resampled at 10 Hz plus its setpoints, the robot
    inflated by ``inflation``): why it fails, or None."""
    if not (zones.keep_in or zones.keep_out or zones.obstacles):
        return None
    times = resample_times(segment.t)
    positions = segment.sample_many(times)[0]
    return zones.violation(positions, inflation)


def response_for(result: PlanResult) -> tuple[PlanResponse, str]:
    """Plan response code and message for a finished core plan.

    SOLVED -> SUCCESS; INVALID_INPUT -> BAD_ARGUMENTS; CANCELLED -> CANCELLED; every other failure
    (infeasible subproblem, penalty blow-up, iteration or time limit) -> NO_PATH_EXISTS. A failure
    never reports 0 (the flight planner's defect: its failures read as PREEMPTED).
    """
    status = result.status
    if status is PlanStatus.SOLVED:
        return PlanResponse.SUCCESS, result.message
    if status is PlanStatus.INVALID_INPUT:
        return PlanResponse.BAD_ARGUMENTS, result.message
    if status is PlanStatus.CANCELLED:
        return PlanResponse.CANCELLED, result.message
    return PlanResponse.NO_PATH_EXISTS, f"{status.value}: {result.message}"
