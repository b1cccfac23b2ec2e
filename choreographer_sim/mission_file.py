"""Mission files: the scripted test session (the paper's CONOPS), schema and validation.

A mission is: undock (dock -> undock pose), move to HOME, then a list of trajectories, each a
round trip HOME -> waypoints... -> HOME flown once per mode (cold, warm, auto), with virtual
keep-out boxes and per-trajectory planner overrides. Everything is validated before anything
flies: unknown keys, missing poses, non-finite numbers, non-unit quaternions, poses outside the
keep-in zone or inside a virtual obstacle are :class:`MissionError` naming the field
(e.g. ``trajectories[3].waypoints[0].orientation``).

Schema (YAML)::

    name: iss_conops                 # used in the bag's run id
    environment: iss                 # iss | granite
    description: free text
    dock:   {position: [x,y,z], orientation: [qx,qy,qz,qw]}   # where the robot starts
    undock: {position, orientation}  # first pose out of the dock
    home:   {position, orientation}
    modes: {cold: cold, warm: nn, auto: auto}   # the modes flown, in this order, and each one's initial guess
                                     # (cold | nn | nn_set | auto | geometric); default {cold: cold, warm: nn}
    real_time_factor: 10             # sim time per wall time (default 10); the CLI's --real-time-factor wins
    adapt_to_load: true              # lower the pushed iteration limits while the machine runs slow (default)
    planner: scp                     # choreographer planner for the trajectories
    fallback_planner: trapezoidal    # used to recover to HOME after an abort
    defaults: {time_step_s: 0.5, max_iterations: 15, ...}     # planner parameters for every plan
                                     # (model_path: a warm-start model prefix, either architecture)
    abort: {on_localization_loss: true, on_tolerance_violation: true}
    trajectories:
      - id: T01
        category: TransOnly          # TransOnly | Trans+RotOnly | Obs_Seen | Obs_OOD
        waypoints: [{position, orientation}, ...]
        obstacles: [{min: [..], max: [..]}]      # optional virtual keep-outs
        overrides: {time_step_s: 0.4}            # optional, on top of defaults
    faults:                          # optional injected faults (tests, rehearsals)
      - {trajectory: T05, mode: warm, leg: 0, type: localization_loss, at_s: 3.0, duration_s: 20.0}
      - {trajectory: T06, mode: cold, leg: 1, type: hazard, at_s: 2.0, position: [x, y, z]}
        # a hazard on mob/mapper/hazard at_s (sim) into the flight; position default: the middle of the leg
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner_scp.core.errors import ProblemError, check_vector
from planner_scp.core.problem import Box, Environment, State
from planner_scp.files.environment import load_environment
from planner_scp.files.mapping import read_mapping

CATEGORIES = ("TransOnly", "Trans+RotOnly", "Obs_Seen", "Obs_OOD")
#: the modes a trajectory may be flown in, in flight order: the flight's cold start, the paper's learned warm
#: start and ours (``auto``); a mission file's ``modes`` picks which fly and with which initial guess
MODES = ("cold", "warm", "auto")
#: planner parameters a mission may set (names of the planner_scp node's parameters)
PLANNER_PARAMETERS = {"time_step_s", "num_knots", "max_iterations", "osqp_max_iter", "osqp_eps_abs", "osqp_eps_rel",
                      "convergence_tolerance", "max_time", "robot_radius", "clearance", "initial_guess", "model_path"}
FAULT_TYPES = ("localization_loss", "hazard")
#: initial guesses a mode may use (``nn``: the paper's MLP; ``nn_set``: the obstacle-set model)
GUESSES = ("cold", "nn", "nn_set", "auto", "geometric")


class MissionError(ValueError):
    def __init__(self, field_name: str, message: str):
        self.field, self.reason = field_name, message
        super().__init__(f"{field_name}: {message}")


@dataclass(frozen=True)
class Pose:
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]


@dataclass(frozen=True)
class Trajectory:
    id: str
    category: str
    waypoints: tuple[Pose, ...]
    obstacles: tuple[Box, ...] = ()
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def legs(self, home: Pose) -> list[tuple[Pose, Pose]]:
        """The round trip HOME -> waypoints -> HOME as (from, to) legs."""
        stops = [home, *self.waypoints, home]
        return list(itertools.pairwise(stops))


@dataclass(frozen=True)
class Fault:
    trajectory: str
    mode: str
    leg: int
    type: str
    at_s: float
    duration_s: float
    position: tuple[float, float, float] | None = None  # hazard: where (default: the middle of the leg)


@dataclass(frozen=True)
class Mission:
    name: str
    environment: Environment
    dock: Pose
    undock: Pose
    home: Pose
    trajectories: tuple[Trajectory, ...]
    modes: Mapping[str, str]
    planner: str = "scp"
    fallback_planner: str = "trapezoidal"
    defaults: Mapping[str, Any] = field(default_factory=dict)
    abort_on_localization_loss: bool = True
    abort_on_tolerance_violation: bool = True
    faults: tuple[Fault, ...] = ()
    description: str = ""
    source: str = ""
    real_time_factor: float = 10.0
    adapt_to_load: bool = True

    def fault_for(self, trajectory: str, mode: str, leg: int) -> Fault | None:
        return next((f for f in self.faults if (f.trajectory, f.mode, f.leg) == (trajectory, mode, leg)), None)


def _keys(data: Any, allowed: set[str], name: str, required: Sequence[str] = ()) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise MissionError(name, f"expected a mapping, got {type(data).__name__}")
    unknown = set(data) - allowed
    if unknown:
        raise MissionError(f"{name}.{min(unknown)}" if name else min(unknown),
                           f"unknown key (known: {', '.join(sorted(allowed))})")
    for key in required:
        if key not in data:
            raise MissionError(f"{name}.{key}" if name else key, "missing")
    return data


def _pose(data: Any, name: str, env: Environment, radius: float) -> Pose:
    data = _keys(data, {"position", "orientation"}, name, ("position", "orientation"))
    try:
        state = State.parse(data, name)
    except ProblemError as exc:
        raise MissionError(exc.field, exc.reason) from None
    if not env.keep_in.contains(state.position, margin=radius):
        raise MissionError(f"{name}.position", f"{state.position.tolist()} is outside the keep-in zone of '{env.name}' "
                           f"(shrunk by the robot radius {radius} m)")
    if env.planar and abs(state.position[2] - env.plane_z) > 1e-3:
        raise MissionError(f"{name}.position", f"planar environment: z must be {env.plane_z}")
    return Pose(tuple(state.position.tolist()), tuple(state.orientation.tolist()))


def _box(data: Any, name: str) -> Box:
    data = _keys(data, {"min", "max"}, name, ("min", "max"))
    try:
        return Box.from_corners(data["min"], data["max"], name)
    except ProblemError as exc:
        raise MissionError(exc.field, exc.reason) from None


def _params(data: Any, name: str) -> dict[str, Any]:
    data = _keys(data or {}, PLANNER_PARAMETERS, name)
    out = {}
    for key, value in data.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise MissionError(f"{name}.{key}", "must be finite")
        if key == "initial_guess" and value not in GUESSES:
            raise MissionError(f"{name}.{key}", f"unknown initial guess '{value}' ({' | '.join(GUESSES)})")
        if key == "model_path":
            reason = _model_path_problem(value)
            if reason:
                raise MissionError(f"{name}.{key}", reason)
        out[key] = value
    return out


def _model_path_problem(value: Any) -> str | None:
    """Why ``value`` is not a usable warm-start model prefix (None when it is, or empty = shipped model)."""
    if not isinstance(value, str):
        return f"expected a string (model prefix), got {type(value).__name__}"
    from planner_scp.ros.params import PARAMETERS

    return PARAMETERS["model_path"].check(value)


def mission_from_dict(data: Mapping[str, Any], source: str = "") -> Mission:
    top = {"name", "environment", "description", "dock", "undock", "home", "modes", "planner", "fallback_planner",
           "defaults", "abort", "trajectories", "faults", "real_time_factor", "adapt_to_load"}
    data = _keys(data, top, "", ("name", "home", "trajectories"))
    try:
        env = load_environment(str(data.get("environment", "iss")))
    except ProblemError as exc:
        raise MissionError("environment", exc.reason) from None
    radius = env.robot.radius
    home = _pose(data["home"], "home", env, radius)
    dock = _pose(data["dock"], "dock", env, radius) if "dock" in data else home
    undock = _pose(data["undock"], "undock", env, radius) if "undock" in data else dock
    modes = dict(_keys(data.get("modes") or {"cold": "cold", "warm": "nn"}, set(MODES), "modes"))
    for mode, guess in modes.items():
        if guess not in GUESSES:
            raise MissionError(f"modes.{mode}", f"unknown initial guess '{guess}' ({' | '.join(GUESSES)})")
    modes = {mode: modes[mode] for mode in MODES if mode in modes}  # flown in the order of MODES
    rtf = data.get("real_time_factor", 10.0)
    if isinstance(rtf, bool) or not isinstance(rtf, (int, float)) or not (math.isfinite(rtf) and 0 < rtf <= 100):
        raise MissionError("real_time_factor", f"expected a number in (0, 100], got {rtf!r}")
    adapt = data.get("adapt_to_load", True)
    if not isinstance(adapt, bool):
        raise MissionError("adapt_to_load", f"expected true or false, got {adapt!r}")
    abort = _keys(data.get("abort") or {}, {"on_localization_loss", "on_tolerance_violation"}, "abort")
    trajs_d = data["trajectories"]
    if not isinstance(trajs_d, Sequence) or isinstance(trajs_d, str) or not trajs_d:
        raise MissionError("trajectories", "expected a non-empty list")
    trajectories, ids = [], set()
    for i, td in enumerate(trajs_d):
        name = f"trajectories[{i}]"
        td = _keys(td, {"id", "category", "waypoints", "obstacles", "overrides", "description"}, name,
                   ("id", "category", "waypoints"))
        tid = str(td["id"])
        if tid in ids:
            raise MissionError(f"{name}.id", f"duplicate trajectory id '{tid}'")
        ids.add(tid)
        if td["category"] not in CATEGORIES:
            raise MissionError(f"{name}.category", f"unknown category '{td['category']}' (known: {', '.join(CATEGORIES)})")
        wps = td["waypoints"]
        if not isinstance(wps, Sequence) or isinstance(wps, str) or not wps:
            raise MissionError(f"{name}.waypoints", "expected a non-empty list of poses")
        waypoints = tuple(_pose(w, f"{name}.waypoints[{j}]", env, radius) for j, w in enumerate(wps))
        obstacles = tuple(_box(b, f"{name}.obstacles[{j}]") for j, b in enumerate(td.get("obstacles") or []))
        clearance = radius + 0.05
        for j, box in enumerate(obstacles):
            for label, pose in [("home", home), *[(f"{name}.waypoints[{k}]", w) for k, w in enumerate(waypoints)]]:
                sd = float(box.signed_distance(np.asarray(pose.position))[0])
                if sd < clearance:
                    raise MissionError(f"{label}.position" if label != "home" else f"{name}.obstacles[{j}]",
                                       f"within {clearance:.2f} m of {name}.obstacles[{j}] (signed distance {sd:.3f} m)")
        trajectories.append(Trajectory(tid, str(td["category"]), waypoints, obstacles,
                                       _params(td.get("overrides"), f"{name}.overrides")))
    faults = []
    for i, fd in enumerate(data.get("faults") or []):
        name = f"faults[{i}]"
        fd = _keys(fd, {"trajectory", "mode", "leg", "type", "at_s", "duration_s", "position"}, name,
                   ("trajectory", "type"))
        if str(fd["trajectory"]) not in ids:
            raise MissionError(f"{name}.trajectory", f"no trajectory '{fd['trajectory']}'")
        if fd["type"] not in FAULT_TYPES:
            raise MissionError(f"{name}.type", f"unknown fault type (known: {', '.join(FAULT_TYPES)})")
        mode = fd.get("mode", "warm")
        if mode not in modes:
            raise MissionError(f"{name}.mode", f"not a mode this mission flies ({' | '.join(modes)})")
        position = None
        if "position" in fd:
            if fd["type"] != "hazard":
                raise MissionError(f"{name}.position", "only a hazard fault has a position")
            try:
                position = tuple(float(v) for v in check_vector(fd["position"], 3, f"{name}.position"))
            except ProblemError as exc:
                raise MissionError(exc.field, exc.reason) from None
        faults.append(Fault(str(fd["trajectory"]), mode, int(fd.get("leg", 0)), fd["type"], float(fd.get("at_s", 2.0)),
                            float(fd.get("duration_s", 30.0)), position))
    return Mission(name=str(data["name"]), environment=env, dock=dock, undock=undock, home=home,
                   trajectories=tuple(trajectories), modes=modes, planner=str(data.get("planner", "scp")),
                   fallback_planner=str(data.get("fallback_planner", "trapezoidal")),
                   defaults=_params(data.get("defaults"), "defaults"),
                   abort_on_localization_loss=bool(abort.get("on_localization_loss", True)),
                   abort_on_tolerance_violation=bool(abort.get("on_tolerance_violation", True)),
                   faults=tuple(faults), description=str(data.get("description", "")), source=source,
                   real_time_factor=float(rtf), adapt_to_load=adapt)


def load_mission(path: str | Path) -> Mission:
    path = Path(path)
    try:
        data = read_mapping(path, "mission")
    except ProblemError as exc:
        raise MissionError(exc.field, exc.reason) from None
    return mission_from_dict(data, source=str(path))
