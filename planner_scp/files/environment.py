"""Environment files (``config/environments/*.yaml``): workspace, robot, flight mode, sampling ranges."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from planner_scp.core.errors import ProblemError, check_positive, check_vector
from planner_scp.core.problem import Box, Environment, Limits, RobotModel
from planner_scp.files.mapping import read_mapping
from planner_scp.files.resources import config_dir

_ENV_CACHE: dict[str, Environment] = {}


def environment_from_dict(data: Mapping[str, Any], source: str = "environment") -> Environment:
    """Environment from its YAML mapping (see ``config/environments/*.yaml``)."""
    try:
        robot_d = data["robot"]
        robot = RobotModel(name=str(robot_d.get("name", data["name"])),
                           mass=check_positive(robot_d["mass"], f"{source}.robot.mass"),
                           inertia=check_vector(robot_d["inertia"], 3, f"{source}.robot.inertia"),
                           radius=check_positive(robot_d["radius"], f"{source}.robot.radius"))
        keep_in = Box.from_corners(data["keep_in"]["min"], data["keep_in"]["max"], f"{source}.keep_in")
        fm = data["flight_mode"]
        limits = Limits.from_flight_mode(robot, fm["desired_vel"], fm["desired_accel"], fm["desired_omega"], fm["desired_alpha"])
        planar = bool(data.get("planar", False))
        return Environment(name=str(data["name"]), keep_in=keep_in, robot=robot, default_limits=limits,
                           planar=planar, plane_z=float(data["plane_z"]) if planar else None,
                           frame_id=str(data.get("frame_id", "world")), description=str(data.get("description", "")),
                           sampling=dict(data.get("sampling", {})))
    except KeyError as exc:
        raise ProblemError(f"{source}.{exc.args[0]}", "missing") from None


def load_environment(name_or_path: str | Path) -> Environment:
    """Environment by name (``iss``, ``granite``) from the shipped config, or from a YAML path."""
    key = str(name_or_path)
    if key in _ENV_CACHE:
        return _ENV_CACHE[key]
    path = Path(key)
    if not path.suffix:
        path = config_dir() / "environments" / f"{key}.yaml"
        if not path.exists():
            known = sorted(p.stem for p in path.parent.glob("*.yaml"))
            raise ProblemError("environment", f"unknown environment '{key}' (known: {', '.join(known)})")
    env = environment_from_dict(read_mapping(path, "environment"), source=path.stem)
    _ENV_CACHE[key] = env
    return env
