"""Plan requests without ROS: the checks the node applies to a goal, the problem it builds from it, and
the response code of a finished plan.

* :func:`check_request`: a plan request (``nav_msgs/Path``: poses[0] = current pose,
  poses[-1] = goal) -> the Astrobee Plan response code and a message when it is malformed.
* :func:`build_problem`: request + settings + zones -> :class:`~planner_scp.core.problem.PlanProblem`.
* :func:`response_for`: the core's :class:`~planner_scp.core.result.PlanStatus` -> Plan response code.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from planner_scp.core.errors import QUATERNION_NORM_TOLERANCE, ProblemError
from planner_scp.core.problem import MAX_OBSTACLES, Box, Limits, PlanProblem, State
from planner_scp.core.quaternion import angle_between
from planner_scp.core.result import PlanResult, PlanStatus
from planner_scp.files.environment import load_environment
from planner_scp.ros.interface import GoalId, PlanResponse
from planner_scp.ros.params import PlannerSettings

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
    """Keep-in and keep-out boxes as received on ``mob/mapper/zones``."""

    keep_in: tuple[Box, ...] = ()
    keep_out: tuple[Box, ...] = ()

    @property
    def keep_in_bounds(self) -> Box | None:
        """The bounding box of the keep-ins (what the flight planner uses as position bounds)."""
        if not self.keep_in:
            return None
        lo = np.min([b.lo for b in self.keep_in], axis=0)
        hi = np.max([b.hi for b in self.keep_in], axis=0)
        return Box.from_corners(lo, hi, "keep_in")

    def keep_in_for(self, start: np.ndarray, goal: np.ndarray, radius: float) -> Box | None:
        """The position bounds of one plan: the keep-in box that holds both start and goal (shrunk
        by the radius) when one does, else the bounding box of all keep-ins.

        The keep-in is a union of boxes (the JEM: main module plus the wider dock end); its
        bounding box is convex but larger than the union, and a plan that uses the extra room fails
        the choreographer's validation against the union. A box holding both ends is convex and
        inside the union, so plans within it always validate.
        """
        for box in self.keep_in:
            if box.contains(start, margin=radius) and box.contains(goal, margin=radius):
                return box
        return self.keep_in_bounds


def build_problem(request: PlanRequest, settings: PlannerSettings, zones: Zones) -> PlanProblem:
    """The planning problem for a checked request (raises ProblemError naming the field).

    Start = poses[0] at rest, goal = poses[-1] at rest; intermediate poses are not visited (as in
    the flight planner). The keep-in is the received keep-in zone holding both ends, else their
    bounding box (the environment's keep-in until zones arrive); keep-outs are the received boxes.
    """
    env = load_environment(settings.environment)
    first, last = request.poses[0], request.poses[-1]
    bounds = zones.keep_in_for(np.asarray(first.position, float), np.asarray(last.position, float),
                               settings.robot_radius)
    if bounds is not None:
        env = replace(env, keep_in=bounds)
    if len(zones.keep_out) > MAX_OBSTACLES:
        raise ProblemError("zones", f"{len(zones.keep_out)} keep-out zones; at most {MAX_OBSTACLES} are supported")
    start = State(position=np.asarray(first.position, float), orientation=np.asarray(first.orientation, float)
                  / np.linalg.norm(first.orientation))
    goal = State(position=np.asarray(last.position, float), orientation=np.asarray(last.orientation, float)
                 / np.linalg.norm(last.orientation))
    limits = Limits.from_flight_mode(env.robot, settings.desired_vel, settings.desired_accel,
                                     settings.desired_omega, settings.desired_alpha)
    horizon = settings.horizon_s if settings.horizon_rule == "fixed" else None
    num_knots = settings.num_knots or None
    time_step = settings.time_step_s if not settings.num_knots else None
    try:
        return PlanProblem.create(env, start, goal, list(zones.keep_out), limits=limits, horizon_s=horizon,
                                  num_knots=num_knots, time_step_s=time_step, robot_radius=settings.robot_radius,
                                  clearance=settings.clearance, name=f"goal {request.goal_id}",
                                  goal_position_tolerance=settings.goal_tolerance_pos,
                                  goal_attitude_tolerance=settings.goal_tolerance_att,
                                  horizon_margin=settings.horizon_margin)
    except ProblemError as exc:
        if exc.field == "num_knots" and time_step is not None:
            raise ProblemError("time_step_s", f"{exc.reason} (N = ceil(horizon / time_step_s); "
                               f"raise time_step_s or set num_knots)") from None
        raise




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
