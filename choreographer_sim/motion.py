"""The choreographer's rules, without ROS: parameters, plan limits, already-there, tolerances.

* :data:`PARAMETERS`: every choreographer parameter (defaults = ``config/choreographer_sim.yaml``
  and Astrobee's choreographer.config where it has one) with validation;
* :func:`plan_limits`: Astrobee's ``Plan()``: desired_* from the parameters, a negative value
  meaning the flight mode's hard limit, accelerations halved when not face-forward, and a value
  above the hard limit refused (-> PLAN_FAILED);
* :func:`planner_overrides`: the dynamic planner parameters (iterations, tolerances, time step:
  the paper's fix for the flight computer's planning time) to push before each plan;
* :func:`within_tolerance` and :class:`ToleranceMonitor`: the already-there test and the tracking
  tolerance check (a violation must persist for ``tolerance_max_time`` of sim time).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from choreographer_sim.codes import FlightMode, MotionResponse
from planner_scp.core.errors import ProblemError
from planner_scp.core.quaternion import angle_between
from planner_scp.files.environment import load_environment
from planner_scp.ros.params import ParamSpec


def _range(lo: float, hi: float, allow: Sequence[float] = ()) -> Any:
    def check(v: Any) -> str | None:
        if isinstance(v, float) and not math.isfinite(v):
            return f"must be finite, got {v}"
        if v in allow or lo <= v <= hi:
            return None
        extra = f" (or {', '.join(f'{a:g}' for a in allow)} to leave the planner's own value)" if allow else ""
        return f"must be in [{lo:g}, {hi:g}]{extra}, got {v}"
    return check


def _positive(v: Any) -> str | None:
    return None if math.isfinite(v) and v > 0 else f"must be positive, got {v}"


def _env(v: Any) -> str | None:
    try:
        load_environment(v)
    except (ProblemError, OSError, ValueError) as exc:  # OSError: e.g. a name too long for a file
        return f"cannot load environment '{v}': {exc}"
    return None


def _flat_boxes(v: Any) -> str | None:
    return None if len(v) % 6 == 0 else f"needs 6 numbers per box (xmin ymin zmin xmax ymax zmax), got {len(v)}"


def _nonempty(v: Any) -> str | None:
    return None if v else "must not be empty"


#: Choreographer parameters. ``plan_*`` are pushed to the planner before each plan; -1 (or "")
#: leaves the planner's own value. ``desired_*`` < 0 means the flight mode's hard limit.
PARAMETERS: dict[str, ParamSpec] = {p.name: p for p in [
    ParamSpec("planner", "scp", "string", "registered planner to use (scp, trapezoidal, ...)", _nonempty),
    ParamSpec("environment", "iss", "string", "iss | granite | environment YAML: keep-in and flight modes", _env),
    ParamSpec("flight_mode", "nominal", "string", "Astrobee flight mode: off, nominal, difficult, quiet, precision"),
    ParamSpec("zones_file", "", "string", "zone YAML (keepin/keepout lists); empty = the environment's zone file "
              "(config/zones/<environment>.yaml: on the ISS Astrobee's keep-in union and JEM keep-outs)"),
    ParamSpec("keepout_boxes", [], "double_array", "virtual obstacles: boxes of 6 numbers each (min and max corner)",
              _flat_boxes),
    ParamSpec("enable_collision_checking", True, "bool", "react to hazards on mob/mapper/hazard while a segment is "
              "flown: halt and replan around them (enable_replanning) or end with OBSTACLE_DETECTED"),
    ParamSpec("hazard_size", 0.1, "double", "side of the keep-out cube a hazard becomes for the replan, m",
              _range(0.01, 2.0)),
    ParamSpec("enable_validation", True, "bool", "validate segments before flying them"),
    ParamSpec("enable_faceforward", True, "bool", "Astrobee face-forward (false halves the acceleration limits)"),
    ParamSpec("enable_replanning", False, "bool", "on a tracking-tolerance violation or a hazard: halt and replan"),
    ParamSpec("max_replanning_attempts", 10, "int", "replans per motion", _range(1, 999)),
    ParamSpec("replanning_wait", 1.0, "double", "wait before a replan, s (wall clock)", _range(0.0, 3.0)),
    ParamSpec("desired_vel", -1.0, "double", "m/s; < 0: the flight mode's hard limit", _range(-1.0, 1.0)),
    ParamSpec("desired_accel", -1.0, "double", "m/s^2; < 0: hard limit", _range(-1.0, 1.0)),
    ParamSpec("desired_omega", -1.0, "double", "rad/s; < 0: hard limit", _range(-1.0, 3.1416)),
    ParamSpec("desired_alpha", -1.0, "double", "rad/s^2; < 0: hard limit", _range(-1.0, 3.1416)),
    ParamSpec("desired_rate", 1.0, "double", "minimum setpoint rate asked of the planner, Hz", _range(1.0, 62.5)),
    ParamSpec("tolerance_pos", 0.05, "double", "already-there position tolerance, m", _range(0.0, 1.0)),
    ParamSpec("tolerance_att", 0.0872, "double", "already-there attitude tolerance, rad", _range(0.0, 3.1415)),
    ParamSpec("tolerance_max_time", 3.0, "double", "a tracking violation must last this long (sim time), s",
              _range(0.0, 60.0)),
    ParamSpec("timeout_plan_connected", 10.0, "double", "planner topics and parameter service must connect "
              "and accept the parameters within this, s", _positive),
    ParamSpec("timeout_plan_deadline", 10.0, "double", "plan deadline (also pushed as the planner's max_time), s",
              _positive),
    ParamSpec("timeout_plan_response", 10.0, "double", "watchdog: planner feedback or result at least this often, s",
              _positive),
    ParamSpec("robot_radius", 0.30, "double", "sphere radius validated against the zones, m (Astrobee's mapper "
              "inflation: robot_radius 0.28 + collision_distance 0.02)", _range(0.0, 1.0)),
    ParamSpec("validation_rate", 10.0, "double", "resampling rate of the validation, Hz", _range(1.0, 100.0)),
    ParamSpec("pose_timeout", 1.0, "double", "loc/pose older than this (wall clock) counts as no pose; a MOVE "
              "or replan without one waits this long for one before CANNOT_QUERY_ROBOT_POSE, s", _positive),
    ParamSpec("plan_max_iterations", -1, "int", "pushed as the planner's max_iterations", _range(1, 1000, (-1,))),
    ParamSpec("plan_osqp_max_iter", -1, "int", "pushed as osqp_max_iter", _range(1, 1_000_000, (-1,))),
    ParamSpec("plan_osqp_eps_abs", -1.0, "double", "pushed as osqp_eps_abs", _range(1e-12, 1.0, (-1.0,))),
    ParamSpec("plan_osqp_eps_rel", -1.0, "double", "pushed as osqp_eps_rel", _range(0.0, 1.0, (-1.0,))),
    ParamSpec("plan_convergence_tolerance", -1.0, "double", "pushed as convergence_tolerance",
              _range(1e-12, 10.0, (-1.0,))),
    ParamSpec("plan_num_knots", -1, "int", "pushed as num_knots (0: from the time step)", _range(0, 2000, (-1,))),
    ParamSpec("plan_time_step_s", -1.0, "double", "pushed as time_step_s", _range(1e-3, 10.0, (-1.0,))),
    ParamSpec("plan_initial_guess", "", "string", "pushed as initial_guess (cold, nn, nn_set, auto)"),
    ParamSpec("plan_model_path", "", "string", "pushed as model_path (warm-start model prefix)"),
]}

_TYPES = {"bool": (bool,), "int": (int,), "double": (float,), "string": (str,), "double_array": (list, tuple)}


def validate_parameter(name: str, value: Any, flight_modes: Mapping[str, FlightMode] | None = None) -> str | None:
    """Why ``value`` is refused for ``name`` (None when fine)."""
    spec = PARAMETERS.get(name)
    if spec is None:
        return f"unknown parameter '{name}'"
    if spec.kind == "double" and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if spec.kind == "double_array" and not isinstance(value, (list, tuple)):
        try:
            value = list(value)
        except TypeError:
            return f"{name} must be a list of numbers, got {value!r}"
    if not isinstance(value, _TYPES[spec.kind]) or (spec.kind == "int" and isinstance(value, bool)):
        return f"{name} must be a {spec.kind}, got {type(value).__name__} {value!r}"
    if name == "flight_mode" and flight_modes is not None and value not in flight_modes:
        return f"flight_mode must be one of {', '.join(flight_modes)}; got '{value}'"
    if name == "plan_initial_guess" and value not in ("", "cold", "nn", "nn_set", "auto"):
        return f"plan_initial_guess must be empty, cold, nn, nn_set or auto; got '{value}'"
    reason = spec.check(value)
    return f"{name} {reason}" if reason else None


def plan_limits(values: Mapping[str, Any], mode: FlightMode) -> tuple[dict[str, Any] | None, str]:
    """Astrobee's Plan() limits: ({desired_vel, accel, omega, alpha, rate, faceforward}, "") or (None, reason)."""
    divider = 1.0 if values["enable_faceforward"] else 2.0
    out: dict[str, Any] = {}
    for key, hard, div in (("desired_vel", mode.hard_limit_vel, 1.0), ("desired_accel", mode.hard_limit_accel, divider),
                           ("desired_omega", mode.hard_limit_omega, 1.0),
                           ("desired_alpha", mode.hard_limit_alpha, divider)):
        asked = float(values[key])
        limit = hard / div
        value = limit if asked < 0 else asked / div
        if value > limit * (1 + 1e-9):
            return None, (f"{key} {asked:g} exceeds the '{mode.name}' flight mode hard limit {hard:g}"
                          + (" (halved: not face-forward)" if div != 1.0 else ""))
        if value <= 0:
            return None, f"{key} must be positive for planning, got {value:g} (flight mode '{mode.name}')"
        out[key] = value
    rate = float(values["desired_rate"])
    out["desired_rate"] = 1.0 if rate < 0 else rate
    out["faceforward"] = bool(values["enable_faceforward"])
    out["max_time"] = float(values["timeout_plan_deadline"])
    return out, ""


_OVERRIDES = (("plan_max_iterations", "max_iterations"), ("plan_osqp_max_iter", "osqp_max_iter"),
              ("plan_osqp_eps_abs", "osqp_eps_abs"), ("plan_osqp_eps_rel", "osqp_eps_rel"),
              ("plan_convergence_tolerance", "convergence_tolerance"), ("plan_num_knots", "num_knots"),
              ("plan_time_step_s", "time_step_s"), ("plan_initial_guess", "initial_guess"),
              ("plan_model_path", "model_path"))


def planner_overrides(values: Mapping[str, Any]) -> dict[str, Any]:
    """The planner parameters to push (the ``plan_*`` parameters that are set)."""
    out = {}
    for ours, theirs in _OVERRIDES:
        v = values[ours]
        if v == "" or (not isinstance(v, str) and v == -1):
            continue
        out[theirs] = v
    return out


def within_tolerance(pa: Sequence[float], qa: Sequence[float], pb: Sequence[float], qb: Sequence[float],
                     tol_pos: float, tol_att: float) -> bool:
    """Astrobee's WithinTolerance: distance <= tol_pos and rotation angle <= tol_att."""
    if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb)) and np.all(np.isfinite(qa))
            and np.all(np.isfinite(qb))):
        return False
    if np.linalg.norm(qa) == 0 or np.linalg.norm(qb) == 0:
        return False
    dp = float(np.linalg.norm(np.subtract(pa, pb)))
    da = float(angle_between(np.asarray(qa, float), np.asarray(qb, float)))
    return dp <= tol_pos and da <= tol_att


@dataclass
class ToleranceMonitor:
    """Reports a tracking violation once it has lasted ``max_time`` seconds (0-tolerances are off)."""

    mode: FlightMode
    max_time: float = 3.0

    def __post_init__(self) -> None:
        self._since: dict[str, float] = {}

    def update(self, t: float, position: float, attitude: float, velocity: float, omega: float
               ) -> tuple[MotionResponse, str] | None:
        """Feed one control step's errors (sim time ``t``); (code, message) once a violation has lasted long enough."""
        checks = (("position", position, self.mode.tolerance_pos, MotionResponse.TOLERANCE_VIOLATION_POSITION, "m"),
                  ("attitude", attitude, self.mode.tolerance_att, MotionResponse.TOLERANCE_VIOLATION_ATTITUDE, "rad"),
                  ("velocity", velocity, self.mode.tolerance_vel, MotionResponse.TOLERANCE_VIOLATION_VELOCITY, "m/s"),
                  ("omega", omega, self.mode.tolerance_omega, MotionResponse.TOLERANCE_VIOLATION_OMEGA, "rad/s"))
        for name, err, tol, code, unit in checks:
            if tol <= 0 or err <= tol:
                self._since.pop(name, None)
                continue
            start = self._since.setdefault(name, t)
            if t - start >= self.max_time:
                return code, (f"{name} tracking error {err:.4g} {unit} above the '{self.mode.name}' tolerance "
                              f"{tol:g} {unit} for {t - start:.2f} s")
        return None
