"""Astrobee's planner interface as this package speaks it: names, topics, result codes, goal ids.

Shared by the planner node and everything that talks to it (the choreographer, the trapezoidal
planner, the simulator, the mission runner, tests and benchmarks), so none of them imports the node.
No ROS import here: the choreographer's and the trapezoidal planner's logic use the codes without ROS.
The QoS profiles of these topics are in :mod:`planner_scp.ros.qos`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any

#: Name the planner registers under (Astrobee: node ``planner_<name>``, topics ``mob/planner_<name>/plan``).
PLANNER_NAME = "scp"
PLANNER_DESCRIPTION = "GuSTO SCP planner (OSQP subproblems, learned warm start)"
#: Latched registration of planners: key = planner name, value = description ("" = unregistered).
REGISTER_TOPIC = "mob/planner/register"
#: Keep-in / keep-out zones (visualization_msgs/MarkerArray, latched).
ZONES_TOPIC = "mob/mapper/zones"
#: Astrobee's FlightUtil MIN_CONTROL_RATE: setpoints at least this often.
MIN_CONTROL_RATE_HZ = 1.0


def plan_topic(name: str, leaf: str) -> str:
    """``mob/planner_<name>/plan/<leaf>``: the topics of planner ``name`` (Astrobee's action name + leaf)."""
    return f"mob/planner_{name}/plan/{leaf}"


class PlanResponse(IntEnum):
    """Astrobee's ``ff_msgs/Plan`` result codes: > 0 success, 0 preempted, < 0 failure."""

    ALREADY_THERE = 3
    CANCELLED = 2
    SUCCESS = 1
    PREEMPTED = 0
    NOT_ENOUGH_STATES = -1
    OBSTACLES_NOT_SUPPORTED = -2
    BAD_STATE_TRANSITION = -3
    CANNOT_LOAD_FLIGHT_DATA = -4
    CANNOT_LOAD_GENERAL_CONFIG = -5
    NO_PATH_EXISTS = -6
    PROBLEM_CONNECTING_TO_SERVICES = -7
    BAD_ARGUMENTS = -8


def level_for(code: PlanResponse) -> int:
    """diagnostic_msgs/DiagnosticStatus level: OK (0) for success, WARN (1) preempt/cancel, ERROR (2)."""
    if code > 0 and code != PlanResponse.CANCELLED:
        return 0
    if code in (PlanResponse.PREEMPTED, PlanResponse.CANCELLED):
        return 1
    return 2


def format_value(value: Any) -> str:
    """Values of DiagnosticStatus key/value pairs: floats with 6 significant digits, NaN as 'nan'."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


@dataclass(frozen=True)
class GoalId:
    """A goal is named by the ``header.stamp`` of its request."""

    sec: int
    nanosec: int

    def __str__(self) -> str:
        return f"{self.sec}.{self.nanosec:09d}"

    @property
    def nanoseconds(self) -> int:
        """The stamp in nanoseconds."""
        return self.sec * 1_000_000_000 + self.nanosec
