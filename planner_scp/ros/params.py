"""The planner node's parameters: one schema from which the node declares, validates and applies them
and from which ``config/planner_scp.yaml`` is written.

* :data:`SECTIONS` / :data:`PARAMETERS`: every ROS 2 parameter with its default, type, meaning and
  validation rule. The solver's parameters name the :class:`~planner_scp.scp.config.GustoConfig` field
  they set and take its default unless the node's differs (``max_time``: a plan's time budget), so a
  default lives in one place; :func:`validate_parameter` returns the rejection reason a
  ``set_parameters`` caller sees.
* :class:`PlannerSettings`: one consistent snapshot of the parameters, taken when a plan starts,
  so that a parameter change takes effect on the next plan and never half-way through one.
* :func:`params_yaml`: the shipped parameter file's text (``python -m planner_scp.ros.params`` prints it;
  a test checks that ``config/planner_scp.yaml`` is exactly that).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import MAX_KNOTS, MIN_KNOTS
from planner_scp.files.environment import load_environment
from planner_scp.ros.interface import MIN_CONTROL_RATE_HZ
from planner_scp.scp.config import QP_FALLBACKS, GustoConfig
from planner_scp.scp.qp.interior_point import require_clarabel

#: Initial-guess kinds the ``initial_guess`` parameter accepts (``nn``: the paper's MLP, ``nn_set``: the
#: obstacle-set model that sees every obstacle; both use ``model_path`` when it is set).
INITIAL_GUESSES = ("cold", "nn", "auto", "nn_set")
HORIZON_RULES = ("auto", "fixed")
#: the solver's defaults, by GustoConfig's flat field names
GUSTO_DEFAULTS = GustoConfig().to_dict()


@dataclass(frozen=True)
class ParamSpec:
    """One ROS 2 parameter: ``kind`` is ``bool``, ``int``, ``double`` or ``string``; ``gusto_field`` the
    GustoConfig field it sets (None: the node's own)."""

    name: str
    default: Any
    kind: str
    description: str
    check: Callable[[Any], str | None] = field(default=lambda v: None, repr=False)
    gusto_field: str | None = None


def solver_param(name: str, kind: str, description: str, check: Callable[[Any], str | None] = lambda v: None,
                 gusto_field: str | None = None, default: Any = None) -> ParamSpec:
    """A parameter that sets GustoConfig's ``gusto_field`` (default: ``name``), with that field's default
    unless ``default`` is given."""
    target = gusto_field or name
    return ParamSpec(name, GUSTO_DEFAULTS[target] if default is None else default, kind, description, check, target)


def _int_in(lo: int, hi: int, allow: Sequence[int] = ()) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if v in allow or lo <= v <= hi:
            return None
        extra = f" (or {', '.join(map(str, allow))})" if allow else ""
        return f"must be an integer in [{lo}, {hi}]{extra}, got {v}"
    return check


def _float_in(lo: float, hi: float, lo_open: bool = False, allow_zero: bool = False) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if not math.isfinite(v):
            return f"must be finite, got {v}"
        if allow_zero and v == 0:
            return None
        if (v > lo if lo_open else v >= lo) and v <= hi:
            return None
        bracket = "(" if lo_open else "["
        zero = " or 0" if allow_zero else ""
        return f"must be in {bracket}{lo:g}, {hi:g}]{zero}, got {v:g}"
    return check


def _one_of(options: Sequence[str]) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        return None if v in options else f"must be one of {', '.join(options)}; got '{v}'"
    return check


def _check_qp_fallback(v: Any) -> str | None:
    """One of QP_FALLBACKS, and installed (so that a plan never fails for want of it)."""
    wrong = _one_of(QP_FALLBACKS)(v)
    if wrong or not v:
        return wrong
    try:
        require_clarabel()
    except ProblemError as exc:
        return exc.reason
    return None


def _check_environment(v: Any) -> str | None:
    try:
        load_environment(v)
    except (ProblemError, OSError, ValueError) as exc:  # OSError: e.g. a name too long for a file
        return f"cannot load environment '{v}': {exc}"
    return None


def _check_model_path(v: Any) -> str | None:
    """A model is a prefix with weights ``PREFIX.pt`` and sidecar ``PREFIX.json`` (either may be named)."""
    if not v:
        return None
    root, ext = os.path.splitext(v)
    prefix = root if ext in (".pt", ".json") else v
    missing = [p for p in (prefix + ".pt", prefix + ".json") if not os.path.isfile(p)]
    if missing:
        return (f"model '{v}' does not exist: {', '.join(missing)} missing (a model is PREFIX.pt + PREFIX.json; "
                "empty = the shipped default model)")
    return None


def _check_zones_file(v: Any) -> str | None:
    if not v:
        return None
    from planner_scp.files.zones import load_zone_file

    try:
        load_zone_file(v)
    except ProblemError as exc:
        return f"cannot load zones '{v}': {exc}"
    return None


#: Every parameter of the node, in declaration order, in the sections of config/planner_scp.yaml.
SECTIONS: tuple[tuple[str, tuple[ParamSpec, ...]], ...] = (
    ("", (
        ParamSpec("environment", "iss", "string",
                  "workspace and robot: 'iss', 'granite' or a path to an environment YAML file", _check_environment),
    )),
    ("GuSTO / OSQP", (
        solver_param("max_iterations", "int", "SCP (GuSTO outer) iteration limit", _int_in(1, 1000)),
        solver_param("osqp_max_iter", "int", "OSQP ADMM iteration limit per QP", _int_in(1, 1_000_000)),
        solver_param("osqp_eps_abs", "double", "OSQP absolute tolerance (solutions are polished)",
                  _float_in(0.0, 1.0, lo_open=True)),
        solver_param("osqp_eps_rel", "double", "OSQP relative tolerance", _float_in(0.0, 1.0)),
        solver_param("osqp_fallback", "string", "a QP OSQP leaves at osqp_max_iter is solved again by: '' "
                     "(nothing) or 'clarabel' (interior point, extra ipm)", _check_qp_fallback),
        solver_param("convergence_tolerance", "double",
                  "accepted SCP step (scaled max-norm) that counts as converged", _float_in(0.0, 10.0, lo_open=True)),
        solver_param("dual_warm_start", "bool",
                  "first QP: OSQP multipliers estimated from the initial guess (false: zero, as flown)"),
        solver_param("dual_restart", "bool",
                  "after an accepted SCP step: multipliers re-estimated for the new linearisation"),
        solver_param("equality_start", "bool",
                  "first QP: the guess's Newton point (the QP solved by dual active-set steps) is a start "
                  "candidate (needs dual_warm_start)"),
        solver_param("equality_start_max_knots", "int", "equality_start applies where N is at most this",
                  _int_in(0, 1_000_000)),
        solver_param("newton_restart", "bool",
                  "after an accepted SCP step: the new QP's Newton point is a restart candidate"),
        solver_param("lazy_trust_region", "bool",
                  "leave the trust-region rows out of the QP until a solution leaves the trust region"),
        solver_param("coarse_start", "bool",
                  "a guess with 100 knots or more inside the keep-outs is first solved on a grid ten times coarser (at least 40 knots)"),
    )),
    ("discretisation and horizon", (
        ParamSpec("num_knots", 100, "int", "N, the number of time intervals; 0 = ceil(horizon / time_step_s)",
                  _int_in(MIN_KNOTS, MAX_KNOTS, allow=(0,))),
        ParamSpec("time_step_s", 0.2, "double", "time step used when num_knots is 0, s", _float_in(0.0, 10.0, lo_open=True)),
        ParamSpec("horizon_rule", "auto", "string",
                  "'auto': horizon_margin x the limit-respecting trapezoid time (min 5 s); 'fixed': horizon_s",
                  _one_of(HORIZON_RULES)),
        ParamSpec("horizon_s", 20.0, "double", "horizon when horizon_rule is 'fixed', s", _float_in(0.0, 3600.0, lo_open=True)),
        ParamSpec("horizon_margin", 1.5, "double", "margin of the 'auto' horizon rule", _float_in(1.0, 10.0)),
    )),
    ("warm start", (
        ParamSpec("initial_guess", "auto", "string", "initial guess: auto | cold | nn | nn_set", _one_of(INITIAL_GUESSES)),
        ParamSpec("model_path", "", "string",
                  "warm-start model weights (either architecture); empty = the shipped model of the guess kind",
                  _check_model_path),
    )),
    ("how close the trajectory must end to the goal", (
        ParamSpec("goal_tolerance_pos", 0.01, "double", "distance the trajectory may end from the goal, m",
                  _float_in(0.0, 1.0, lo_open=True)),
        ParamSpec("goal_tolerance_att", 0.01, "double", "attitude error the trajectory may end with, rad",
                  _float_in(0.0, 3.1416, lo_open=True)),
    )),
    ("robot and keep-out margin", (
        ParamSpec("robot_radius", 0.26, "double", "robot radius used against keep-out boxes, m", _float_in(0.0, 1.0)),
        ParamSpec("clearance", 0.05, "double", "extra clearance from keep-out boxes beyond the radius, m",
                  _float_in(0.0, 1.0)),
    )),
    ("zones (replaced at run time by what arrives on mob/mapper/zones)", (
        ParamSpec("zones_file", "", "string",
                  "zone YAML (keep-in union + keep-outs); empty = the environment's (config/zones/<env>.yaml)",
                  _check_zones_file),
        ParamSpec("zone_inflation", 0.30, "double",
                  "robot inflation against the zones, as the choreographer validates (Astrobee: 0.28 + 0.02), m",
                  _float_in(0.0, 1.0)),
    )),
    ("Astrobee Plan-goal fields, pushed by the choreographer before each plan", (
        ParamSpec("faceforward", False, "bool",
                  "Astrobee's face-forward flag; the SCP planner plans holonomic 6-DOF motions and only reports it"),
        ParamSpec("desired_vel", 0.2, "double", "speed limit, m/s", _float_in(0.0, 1.0, lo_open=True)),
        ParamSpec("desired_accel", 0.0175, "double", "acceleration limit (force limit = mass x this), m/s^2",
                  _float_in(0.0, 1.0, lo_open=True)),
        ParamSpec("desired_omega", 0.1745, "double", "angular rate limit, rad/s", _float_in(0.0, 3.1416, lo_open=True)),
        ParamSpec("desired_alpha", 0.1745, "double",
                  "angular acceleration limit (moment limit = min(J) x this), rad/s^2", _float_in(0.0, 3.1416, lo_open=True)),
        ParamSpec("desired_rate", 1.0, "double", "minimum setpoint rate of the returned segment, Hz",
                  _float_in(MIN_CONTROL_RATE_HZ, 62.5)),
        solver_param("max_time", "double", "time budget of one plan, s (0 = none)", _float_in(0.0, 3600.0, allow_zero=True),
                     gusto_field="time_limit_s", default=10.0),
    )),
)
PARAMETERS: dict[str, ParamSpec] = {p.name: p for _, specs in SECTIONS for p in specs}

_PY_TYPES = {"bool": (bool,), "int": (int,), "double": (float,), "string": (str,)}


def validate_parameter(name: str, value: Any) -> str | None:
    """The reason ``value`` is not acceptable for parameter ``name``, or None when it is."""
    spec = PARAMETERS.get(name)
    if spec is None:
        return f"unknown parameter '{name}' (known: {', '.join(PARAMETERS)})"
    if spec.kind == "double" and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, _PY_TYPES[spec.kind]) or (spec.kind == "int" and isinstance(value, bool)):
        return f"{name} must be a {spec.kind}, got {type(value).__name__} {value!r}"
    reason = spec.check(value)
    return f"{name} {reason}" if reason else None


def default_parameters() -> dict[str, Any]:
    """Every parameter at its default."""
    return {name: spec.default for name, spec in PARAMETERS.items()}


@dataclass(frozen=True)
class PlannerSettings:
    """A validated snapshot of all parameters (see :data:`PARAMETERS` for their meaning)."""

    values: Mapping[str, Any]

    @staticmethod
    def from_parameters(values: Mapping[str, Any]) -> PlannerSettings:
        """Defaults overridden by ``values``, every value validated (ProblemError names the first bad one)."""
        merged = default_parameters()
        merged.update(values)
        for name, value in merged.items():
            reason = validate_parameter(name, value)
            if reason:
                raise ProblemError(name, reason)
        merged = {k: (float(v) if PARAMETERS[k].kind == "double" else v) for k, v in merged.items()}
        return PlannerSettings(values=dict(merged))

    def __getattr__(self, name: str) -> Any:
        values = object.__getattribute__(self, "values")
        if name in values:
            return values[name]
        raise AttributeError(name)

    def gusto_config(self) -> GustoConfig:
        """The GuSTO/OSQP configuration these settings ask for."""
        return GustoConfig().with_overrides({spec.gusto_field: self.values[name]
                                             for name, spec in PARAMETERS.items() if spec.gusto_field})


# ----------------------------------------------------------------------------- the shipped parameter file

YAML_HEADER = """\
# planner_scp node parameters (ROS 2 params-file format).
#   ros2 run planner_scp planner_scp --ros-args --params-file config/planner_scp.yaml
# The node loads this shipped file first on its own; a --params-file you pass overrides it.
# Every value is changeable at run time (ros2 param set / rcl_interfaces SetParameters); a bad
# value is rejected with the reason. Written from the schema in planner_scp/ros/params.py
# (python -m planner_scp.ros.params > config/planner_scp.yaml): change the schema, not this file.
"""


def _yaml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if value else '""'
    return repr(value)


def params_yaml() -> str:
    """The text of ``config/planner_scp.yaml``: every parameter at its default, with its description."""
    lines = [YAML_HEADER.rstrip("\n"), "planner_scp:", "  ros__parameters:"]
    for title, specs in SECTIONS:
        if title:
            lines.append(f"    # {title}")
        for spec in specs:
            lines.append(f"    {spec.name}: {_yaml_value(spec.default)}".ljust(36) + f"# {spec.description}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(params_yaml())
