"""Everything the planner_scp ROS 2 node decides, without ROS: parameters, goal checks, problem building.

The node (planner_scp.node) only moves data between messages and these functions, so that the
rules below are testable without a DDS participant:

* :data:`PARAMETERS`: every ROS 2 parameter with its default (the same values as
  ``config/planner_scp.yaml``), type, meaning and validation rule; :func:`validate_parameter`
  returns the rejection reason a ``set_parameters`` caller sees.
* :class:`PlannerSettings`: one consistent snapshot of the parameters, taken when a plan starts,
  so that a parameter change takes effect on the next plan and never half-way through one.
* :func:`check_request`: a plan request (``nav_msgs/Path``: poses[0] = current pose,
  poses[-1] = goal) -> the Astrobee Plan response code and a message when it is malformed.
* :func:`build_problem`: request + settings + zones -> :class:`~planner_scp.core.problem.PlanProblem`.
* :func:`response_for`: the core's :class:`~planner_scp.core.result.PlanStatus` -> Plan response code.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from planner_scp.core.errors import QUATERNION_NORM_TOLERANCE, ProblemError
from planner_scp.core.problem import MAX_KNOTS, MAX_OBSTACLES, MIN_KNOTS, Box, Limits, PlanProblem, State
from planner_scp.core.quaternion import angle_between
from planner_scp.core.result import PlanResult, PlanStatus
from planner_scp.files.environment import load_environment

if TYPE_CHECKING:
    from planner_scp.scp.config import GustoConfig

#: Name the planner registers under (Astrobee: node ``planner_<name>``, topics ``mob/planner_<name>/plan``).
PLANNER_NAME = "scp"
PLANNER_DESCRIPTION = "GuSTO SCP planner (OSQP subproblems, learned warm start)"
#: Initial-guess kinds the ``initial_guess`` parameter accepts (``nn``: the paper's MLP, ``nn_set``: the
#: obstacle-set model that sees every obstacle; both use ``model_path`` when it is set).
INITIAL_GUESSES = ("cold", "nn", "auto", "nn_set")
HORIZON_RULES = ("auto", "fixed")
#: Astrobee's FlightUtil MIN_CONTROL_RATE: setpoints at least this often.
MIN_CONTROL_RATE_HZ = 1.0
#: Moves smaller than this (both) are answered ALREADY_THERE without solving.
ALREADY_THERE_POSITION_M = 1e-3
ALREADY_THERE_ATTITUDE_RAD = 1e-3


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


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class ParamSpec:
    """One ROS 2 parameter: ``kind`` is ``bool``, ``int``, ``double`` or ``string``."""

    name: str
    default: Any
    kind: str
    description: str
    check: Callable[[Any], str | None] = field(default=lambda v: None, repr=False)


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


def _check_environment(v: Any) -> str | None:
    try:
        load_environment(v)
    except (ProblemError, FileNotFoundError) as exc:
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


#: Every parameter of the node, in declaration order. Defaults equal config/planner_scp.yaml.
PARAMETERS: dict[str, ParamSpec] = {p.name: p for p in [
    ParamSpec("environment", "iss", "string",
              "workspace and robot: 'iss', 'granite' or a path to an environment YAML file", _check_environment),
    ParamSpec("max_iterations", 20, "int", "SCP (GuSTO outer) iteration limit", _int_in(1, 1000)),
    ParamSpec("osqp_max_iter", 4000, "int", "OSQP ADMM iteration limit per QP", _int_in(1, 1_000_000)),
    ParamSpec("osqp_eps_abs", 1e-4, "double", "OSQP absolute tolerance (solutions are polished)",
              _float_in(0.0, 1.0, lo_open=True)),
    ParamSpec("osqp_eps_rel", 1e-4, "double", "OSQP relative tolerance", _float_in(0.0, 1.0)),
    ParamSpec("convergence_tolerance", 1e-3, "double",
              "accepted SCP step (scaled max-norm) that counts as converged", _float_in(0.0, 10.0, lo_open=True)),
    ParamSpec("dual_warm_start", True, "bool",
              "first QP: OSQP multipliers estimated from the initial guess (false: zero, as flown)"),
    ParamSpec("dual_restart", True, "bool",
              "after an accepted SCP step: multipliers re-estimated for the new linearisation"),
    ParamSpec("equality_start", True, "bool",
              "first QP starts ADMM from the guess's equality-constrained Newton point (needs dual_warm_start)"),
    ParamSpec("equality_start_max_knots", 200, "int", "equality_start applies where N is at most this",
              _int_in(0, 1_000_000)),
    ParamSpec("num_knots", 100, "int", "N, the number of time intervals; 0 = ceil(horizon / time_step_s)",
              _int_in(MIN_KNOTS, MAX_KNOTS, allow=(0,))),
    ParamSpec("time_step_s", 0.2, "double", "time step used when num_knots is 0, s", _float_in(0.0, 10.0, lo_open=True)),
    ParamSpec("horizon_rule", "auto", "string",
              "'auto': horizon_margin x the limit-respecting trapezoid time (min 5 s); 'fixed': horizon_s",
              _one_of(HORIZON_RULES)),
    ParamSpec("horizon_s", 20.0, "double", "horizon when horizon_rule is 'fixed', s", _float_in(0.0, 3600.0, lo_open=True)),
    ParamSpec("horizon_margin", 1.5, "double", "margin of the 'auto' horizon rule", _float_in(1.0, 10.0)),
    ParamSpec("initial_guess", "auto", "string", "initial guess: auto | cold | nn | nn_set", _one_of(INITIAL_GUESSES)),
    ParamSpec("model_path", "", "string", "warm-start model weights (either architecture); empty = the shipped model of the guess kind", _check_model_path),
    ParamSpec("goal_tolerance_pos", 0.01, "double", "distance the trajectory may end from the goal, m",
              _float_in(0.0, 1.0, lo_open=True)),
    ParamSpec("goal_tolerance_att", 0.01, "double", "attitude error the trajectory may end with, rad",
              _float_in(0.0, 3.1416, lo_open=True)),
    ParamSpec("robot_radius", 0.26, "double", "robot radius used against keep-out boxes, m", _float_in(0.0, 1.0)),
    ParamSpec("clearance", 0.05, "double", "extra clearance from keep-out boxes beyond the radius, m",
              _float_in(0.0, 1.0)),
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
    ParamSpec("max_time", 10.0, "double", "time budget of one plan, s (0 = none)", _float_in(0.0, 3600.0, allow_zero=True)),
]}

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
        """The GuSTO/OSQP configuration these settings ask for (gusto is imported lazily: it loads OSQP)."""
        from planner_scp.scp.config import GustoConfig

        return GustoConfig().with_overrides({
            "max_iterations": self.values["max_iterations"],
            "osqp_max_iter": self.values["osqp_max_iter"],
            "osqp_eps_abs": self.values["osqp_eps_abs"],
            "osqp_eps_rel": self.values["osqp_eps_rel"],
            "convergence_tolerance": self.values["convergence_tolerance"],
            "dual_warm_start": self.values["dual_warm_start"],
            "dual_restart": self.values["dual_restart"],
            "equality_start": self.values["equality_start"],
            "equality_start_max_knots": self.values["equality_start_max_knots"],
            "time_limit_s": self.values["max_time"],
        })


# ----------------------------------------------------------------------------- requests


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


# ----------------------------------------------------------------------------- zones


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
    from dataclasses import replace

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


# ----------------------------------------------------------------------------- initial guess

_TORCH_CONFIGURED = False


def _limit_torch_threads() -> None:
    """One intra-op thread: sporadic batch-1 inference from a node is ~10x slower with more (design.md)."""
    global _TORCH_CONFIGURED
    if not _TORCH_CONFIGURED:
        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:
            pass
        _TORCH_CONFIGURED = True


def preload_initial_guess(kind: str, model_path: str = "") -> str:
    """Load torch and the model(s) of ``kind`` now (see :func:`planner_scp.learning.runtime.warm_start.preload`).

    Returns "" or why it failed: a failure costs nothing more than a note, since every plan falls back
    to the cold guess anyway when its learned guess is unavailable (:func:`choose_initial_guess`).
    """
    try:
        from planner_scp.learning.runtime import warm_start

        warm_start.preload(kind, model_path or None)
    except Exception as exc:  # noqa: BLE001 - the plan will say so again and use cold
        return f"{kind} initial guess not loaded ({type(exc).__name__}: {exc}); plans will fall back to cold"
    return ""


def choose_initial_guess(problem: PlanProblem, kind: str, model_path: str = "") -> tuple[Any, str, str]:
    """(initial_guess argument for ``gusto.plan``, kind actually used, note).

    ``cold`` is passed through. For ``nn``/``nn_set``/``auto`` the learned provider is asked here, and any
    failure (module missing, model file unreadable, prediction not finite) falls back to the cold
    guess with the reason in ``note``, so that a broken model never costs a plan.
    """
    if kind == "cold":
        return "cold", "cold", ""
    _limit_torch_threads()
    from planner_scp.guesses import resolve as guesses

    try:
        provider: Any = kind
        if model_path:
            from planner_scp.learning.runtime import warm_start  # type: ignore[attr-defined]

            factory = getattr(warm_start, "provider", None)
            if factory is None:
                raise ImportError("planner_scp.learning.runtime.warm_start has no provider(kind, model_path)")
            provider = factory(kind, model_path)
        traj, used = guesses.resolve_guess(provider, problem)
        return traj, used, ""
    except Exception as exc:  # noqa: BLE001 - any failure of the learned guess falls back to cold
        return "cold", "cold", f"{kind} initial guess unavailable ({type(exc).__name__}: {exc}); used cold"
