"""Astrobee's mobility result codes, motion states and flight modes (reference/astrobee_interface.md)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class MotionResponse(IntEnum):
    """``ff_msgs/Motion`` result codes: > 0 success, 0 preempted, < 0 failure."""

    ALREADY_THERE = 2
    SUCCESS = 1
    PREEMPTED = 0
    PLAN_FAILED = -1
    VALIDATE_FAILED = -2
    PMC_FAILED = -3
    CONTROL_FAILED = -4
    OBSTACLE_DETECTED = -5
    REPLAN_NOT_ENOUGH_TIME = -6
    REPLAN_FAILED = -7
    REVALIDATE_FAILED = -8
    NOT_IN_WAITING_MODE = -9
    INVALID_FLIGHT_MODE = -10
    UNEXPECTED_EMPTY_SEGMENT = -11
    COULD_NOT_RESAMPLE = -12
    UNEXPECTED_EMPTY_STATES = -13
    INVALID_COMMAND = -14
    CANNOT_QUERY_ROBOT_POSE = -15
    NOT_ON_FIRST_POSE = -16
    BAD_DESIRED_VELOCITY = -17
    BAD_DESIRED_ACCELERATION = -18
    BAD_DESIRED_OMEGA = -19
    BAD_DESIRED_ALPHA = -20
    BAD_DESIRED_RATE = -21
    TOLERANCE_VIOLATION_POSITION_ENDPOINT = -22
    TOLERANCE_VIOLATION_POSITION = -23
    TOLERANCE_VIOLATION_ATTITUDE = -24
    TOLERANCE_VIOLATION_VELOCITY = -25
    TOLERANCE_VIOLATION_OMEGA = -26
    VIOLATES_RESAMPLING = -27
    VIOLATES_KEEP_OUT = -28
    VIOLATES_KEEP_IN = -29
    VIOLATES_MINIMUM_FREQUENCY = -30
    VIOLATES_STATIONARY_ENDPOINT = -31
    VIOLATES_FIRST_IN_PAST = -32
    VIOLATES_MINIMUM_SETPOINTS = -33
    VIOLATES_HARD_LIMIT_VEL = -34
    VIOLATES_HARD_LIMIT_ACCEL = -35
    VIOLATES_HARD_LIMIT_OMEGA = -36
    VIOLATES_HARD_LIMIT_ALPHA = -37
    CANCELLED = -38
    INVALID_REFERENCE_FRAME = -39


class MotionState(IntEnum):
    """``ff_msgs/MotionState`` values (the choreographer's FSM states)."""

    INITIALIZING = 0
    IDLE = 1
    STOPPED = 2
    IDLING = 3
    STOPPING = 4
    PREPPING = 5
    BOOTSTRAPPING = 6
    PLANNING = 7
    PREPARING = 8
    CONTROLLING = 9
    REPLANNING = 10
    HALTING = 11
    REPLAN_WAIT = 12


def level_for(code: int) -> int:
    """DiagnosticStatus level of a response: OK (0) success, WARN (1) preempted/cancelled, ERROR (2)."""
    if code > 0:
        return 0
    if code in (MotionResponse.PREEMPTED, MotionResponse.CANCELLED):
        return 1
    return 2


@dataclass(frozen=True)
class FlightMode:
    """One Astrobee flight mode: hard limits and tracking tolerances (0 disables a tolerance)."""

    name: str
    hard_limit_vel: float
    hard_limit_accel: float
    hard_limit_omega: float
    hard_limit_alpha: float
    tolerance_pos: float
    tolerance_att: float
    tolerance_pos_endpoint: float
    tolerance_vel: float = 0.0
    tolerance_omega: float = 0.0
    tolerance_time: float = 1.0


#: ISS flight modes (astrobee/config/worlds/iss.config). Granite differs only in tolerance_pos.
_ISS = {
    "off": FlightMode("off", 1.0, 1.0, 3.1415, 0.175, 0.1, 0.1745, 0.1),
    "nominal": FlightMode("nominal", 0.2, 0.0175, 0.1745, 0.1745, 0.25, 0.3491, 0.1),
    "difficult": FlightMode("difficult", 0.4, 0.02, 0.5236, 0.25, 0.2, 0.3490, 0.1),
    "quiet": FlightMode("quiet", 0.02, 0.002, 0.0174, 0.0174, 0.1, 0.1745, 0.1),
    "precision": FlightMode("precision", 0.02, 0.01, 0.1745, 0.1745, 0.1, 0.1745, 0.1),
}
_GRANITE_TOL_POS = {"nominal": 0.2}


def flight_modes(environment: str = "iss") -> dict[str, FlightMode]:
    """The flight-mode table of ``environment`` (``iss`` or ``granite``; anything else: ISS values)."""
    if environment != "granite":
        return dict(_ISS)
    from dataclasses import replace

    return {k: replace(v, tolerance_pos=_GRANITE_TOL_POS.get(k, v.tolerance_pos)) for k, v in _ISS.items()}
