"""planner_scp: learning-accelerated GuSTO trajectory planning for Astrobee.

Rooms, each importing only those before it (``test/architecture/test_import_graph.py`` checks it):
core (the problem, dynamics and results; numpy/scipy only), guesses (initial guesses), scp (GustoConfig,
the GuSTO loop, the OSQP subproblem), files (problem, environment and solution files), learning (the
learned warm start, registered into guesses; torch), ros (the ROS 2 node; the only rclpy user), cli.
The names below load lazily, so ``import planner_scp`` stays cheap.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "Box": "planner_scp.core.problem",
    "Environment": "planner_scp.core.problem",
    "Limits": "planner_scp.core.problem",
    "PlanProblem": "planner_scp.core.problem",
    "ProblemError": "planner_scp.core.errors",
    "RobotModel": "planner_scp.core.problem",
    "State": "planner_scp.core.problem",
    "load_environment": "planner_scp.files.environment",
    "load_problem": "planner_scp.files.problem_file",
    "GustoConfig": "planner_scp.scp.config",
    "plan": "planner_scp.scp.gusto",
    "PlanResult": "planner_scp.core.result",
    "PlanStatus": "planner_scp.core.result",
}

__all__ = [
    "Box",
    "Environment",
    "GustoConfig",
    "Limits",
    "PlanProblem",
    "PlanResult",
    "PlanStatus",
    "ProblemError",
    "RobotModel",
    "State",
    "load_environment",
    "load_problem",
    "plan",
]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'planner_scp' has no attribute {name!r}")
