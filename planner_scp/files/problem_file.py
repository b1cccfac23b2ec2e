"""Problem files (YAML or JSON): the mapping the README documents -> a validated PlanProblem.

A file's ``solver:`` section holds flat :class:`~planner_scp.scp.config.GustoConfig` overrides; they
are checked here, when the file is read, so a bad name or value is reported with its field.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from planner_scp.core.errors import ProblemError, check_positive, check_vector
from planner_scp.core.problem import Box, Limits, PlanProblem, State
from planner_scp.files.environment import load_environment
from planner_scp.files.mapping import read_mapping
from planner_scp.scp.config import GustoConfig

_PROBLEM_KEYS = {"name", "environment", "start", "goal", "obstacles", "limits", "horizon_s", "num_knots",
                 "time_step_s", "goal_tolerance", "robot", "solver", "horizon_margin"}


def problem_from_dict(data: Mapping[str, Any]) -> PlanProblem:
    """Problem from the problem-file mapping (the README documents every key)."""
    if not isinstance(data, Mapping):
        raise ProblemError("problem", "expected a mapping")
    unknown = set(data) - _PROBLEM_KEYS
    if unknown:
        raise ProblemError(min(unknown), f"unknown key (known: {', '.join(sorted(_PROBLEM_KEYS))})")
    env = load_environment(str(data.get("environment", "iss")))
    for key in ("start", "goal"):
        if key not in data:
            raise ProblemError(key, "missing")
    start = State.parse(data["start"], "start")
    goal_d = data["goal"]
    if isinstance(goal_d, Mapping) and set(goal_d) - {"position", "orientation"}:
        raise ProblemError(f"goal.{min(set(goal_d) - {'position', 'orientation'})}",
                           "unknown key (the goal is a pose: position, orientation)")
    goal = State.parse(goal_d, "goal")
    obstacles_d = data.get("obstacles") or []
    if not isinstance(obstacles_d, Sequence) or isinstance(obstacles_d, (str, bytes)):
        raise ProblemError("obstacles", "expected a list of {min: [x,y,z], max: [x,y,z]}")
    obstacles = []
    for i, ob in enumerate(obstacles_d):
        if not isinstance(ob, Mapping) or "min" not in ob or "max" not in ob:
            raise ProblemError(f"obstacles[{i}]", "expected {min: [x, y, z], max: [x, y, z]}")
        obstacles.append(Box.from_corners(ob["min"], ob["max"], f"obstacles[{i}]"))
    limits = env.default_limits
    lim_d = data.get("limits") or {}
    if lim_d:
        allowed = {"v_max", "w_max", "f_max", "m_max"}
        if set(lim_d) - allowed:
            raise ProblemError(f"limits.{min(set(lim_d) - allowed)}", f"unknown key (known: {', '.join(sorted(allowed))})")
        limits = Limits(**{k: check_positive(lim_d.get(k, getattr(limits, k)), f"limits.{k}") for k in allowed})
    tol = data.get("goal_tolerance") or {}
    robot_d = data.get("robot") or {}
    if set(robot_d) - {"radius", "clearance", "mass", "inertia"}:
        raise ProblemError(f"robot.{min(set(robot_d) - {'radius', 'clearance', 'mass', 'inertia'})}", "unknown key")
    if "mass" in robot_d or "inertia" in robot_d:
        robot = replace(env.robot,
                        mass=check_positive(robot_d.get("mass", env.robot.mass), "robot.mass"),
                        inertia=check_vector(robot_d.get("inertia", env.robot.inertia), 3, "robot.inertia"))
        if np.any(robot.inertia <= 0):
            raise ProblemError("robot.inertia", "principal moments must be positive")
        env = replace(env, robot=robot)
    num_knots = data.get("num_knots")
    if num_knots is not None and (isinstance(num_knots, bool) or not isinstance(num_knots, int)):
        raise ProblemError("num_knots", f"must be an integer, got {num_knots!r}")
    solver = data.get("solver") or {}
    if not isinstance(solver, Mapping):
        raise ProblemError("solver", "expected a mapping of GustoConfig overrides")
    GustoConfig().with_overrides(solver, field_prefix="solver")  # validates names and values now
    return PlanProblem.create(
        env, start, goal, obstacles, limits=limits,
        horizon_s=data.get("horizon_s"), num_knots=num_knots, time_step_s=data.get("time_step_s"),
        goal_position_tolerance=tol.get("position", 0.01), goal_attitude_tolerance=tol.get("attitude", 0.01),
        clearance=robot_d.get("clearance", 0.05), robot_radius=robot_d.get("radius"),
        name=str(data.get("name", "")), solver_overrides=solver,
        horizon_margin=check_positive(data.get("horizon_margin", 1.5), "horizon_margin"),
    )


def load_problem(path: str | Path) -> PlanProblem:
    """Load and validate a problem file (YAML or JSON)."""
    return problem_from_dict(read_mapping(Path(path), "problem"))
