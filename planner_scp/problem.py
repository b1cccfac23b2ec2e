"""The Astrobee trajectory problem: robot, environment, limits, start, goal, obstacles, horizon.

Everything here is immutable and validated on construction: a bad value raises
:class:`ProblemError` naming the offending field, so nothing downstream (the QP, the node,
the mission runner) ever sees NaN, a non-unit quaternion or a goal inside an obstacle.

Conventions (see the README): SI units, world frame, quaternions scalar-last
``(qx, qy, qz, qw)`` body-to-world, angular velocity in the body frame.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from planner_scp.quaternion import angle_between, normalize

#: Largest accepted deviation of a given quaternion's norm from 1 before it is rejected.
QUATERNION_NORM_TOLERANCE = 1e-3
#: Knot-count limits the planner accepts (the flight used N = 800).
MIN_KNOTS = 4
MAX_KNOTS = 2000
#: Most keep-out boxes one problem may carry.
MAX_OBSTACLES = 64


class ProblemError(ValueError):
    """Invalid problem input; ``field`` names the offending entry (e.g. ``goal.orientation``)."""

    def __init__(self, field_name: str, message: str):
        self.field = field_name
        self.reason = message
        super().__init__(f"{field_name}: {message}")


def _vector(value: Any, size: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ProblemError(name, f"expected {size} numbers, got {value!r}") from None
    if arr.size != size:
        raise ProblemError(name, f"expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(name, f"must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _positive(value: Any, name: str, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ProblemError(name, f"expected a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ProblemError(name, f"must be {'non-negative' if allow_zero else 'positive'} and finite, got {v}")
    return v


def _unit_quaternion(value: Any, name: str) -> np.ndarray:
    q = _vector(value, 4, name)
    with np.errstate(over="ignore"):
        norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ProblemError(name, f"quaternion [qx, qy, qz, qw] must have unit norm, got norm {norm:.6g}")
    q = normalize(q)
    q.setflags(write=False)
    return q


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``[lo, hi]`` in the world frame."""

    lo: np.ndarray
    hi: np.ndarray

    @staticmethod
    def from_corners(a: Sequence[float], b: Sequence[float], name: str = "box") -> Box:
        """Box from two opposite corners in any order (Astrobee zones may come flipped)."""
        pa, pb = _vector(a, 3, f"{name}.min"), _vector(b, 3, f"{name}.max")
        lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
        if np.any(hi - lo <= 0):
            raise ProblemError(name, f"box must have positive size on every axis, got min {pa.tolist()} max {pb.tolist()}")
        lo.setflags(write=False)
        hi.setflags(write=False)
        return Box(lo, hi)

    @property
    def center(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    @property
    def size(self) -> np.ndarray:
        return self.hi - self.lo

    def inflated(self, margin: float) -> Box:
        return Box(self.lo - margin, self.hi + margin)

    def contains(self, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points ``p`` (..., 3) lie inside the box shrunk by ``margin``."""
        p = np.asarray(p, dtype=float)
        return np.all((p >= self.lo + margin) & (p <= self.hi - margin), axis=-1)

    def signed_distance(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance of points ``p`` (..., 3) to the box and its gradient (unit vectors).

        Positive outside (Euclidean distance to the surface), negative inside (minus the
        distance to the nearest face, whose outward normal is the gradient).
        """
        p = np.asarray(p, dtype=float)
        clamped = np.clip(p, self.lo, self.hi)
        delta = p - clamped
        dist_out = np.linalg.norm(delta, axis=-1)
        # inside: distance to each face, the nearest one wins
        face_dist = np.concatenate([p - self.lo, self.hi - p], axis=-1)  # (..., 6)
        nearest = np.argmin(face_dist, axis=-1)
        inside_depth = np.take_along_axis(face_dist, nearest[..., None], axis=-1)[..., 0]
        normals = np.concatenate([-np.eye(3), np.eye(3)], axis=0)  # outward normals of the 6 faces
        grad_in = normals[nearest]
        outside = dist_out > 1e-12
        safe = np.where(outside, dist_out, 1.0)
        grad_out = delta / safe[..., None]
        sd = np.where(outside, dist_out, -inside_depth)
        grad = np.where(outside[..., None], grad_out, grad_in)
        return sd, grad

    def to_dict(self) -> dict:
        return {"min": self.lo.tolist(), "max": self.hi.tolist()}


@dataclass(frozen=True)
class RobotModel:
    """Rigid-body parameters of the robot (immutable, as pinocchio's Model)."""

    name: str
    mass: float
    inertia: np.ndarray  # principal moments (3,), body frame
    radius: float

    @property
    def inertia_matrix(self) -> np.ndarray:
        return np.diag(self.inertia)


@dataclass(frozen=True)
class Limits:
    """Euclidean-norm limits on speed, rate, force and moment."""

    v_max: float
    w_max: float
    f_max: float
    m_max: float

    @staticmethod
    def from_flight_mode(robot: RobotModel, desired_vel: float, desired_accel: float,
                         desired_omega: float, desired_alpha: float) -> Limits:
        """Astrobee's derivation: F_max = m * accel, M_max = min(J) * alpha."""
        return Limits(
            v_max=_positive(desired_vel, "limits.desired_vel"),
            w_max=_positive(desired_omega, "limits.desired_omega"),
            f_max=robot.mass * _positive(desired_accel, "limits.desired_accel"),
            m_max=float(np.min(robot.inertia)) * _positive(desired_alpha, "limits.desired_alpha"),
        )

    def to_dict(self) -> dict:
        return {"v_max": self.v_max, "w_max": self.w_max, "f_max": self.f_max, "m_max": self.m_max}


@dataclass(frozen=True)
class Environment:
    """A workspace: keep-in box, robot, default limits, planar flag and sampling ranges."""

    name: str
    keep_in: Box
    robot: RobotModel
    default_limits: Limits
    planar: bool = False
    plane_z: float | None = None
    frame_id: str = "world"
    description: str = ""
    sampling: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class State:
    """Full rigid-body state: position, orientation (unit quaternion), velocity, body rate."""

    position: np.ndarray
    orientation: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @staticmethod
    def parse(data: Mapping[str, Any], name: str) -> State:
        if not isinstance(data, Mapping):
            raise ProblemError(name, f"expected a mapping with position and orientation, got {data!r}")
        unknown = set(data) - {"position", "orientation", "velocity", "angular_velocity"}
        if unknown:
            raise ProblemError(f"{name}.{min(unknown)}", "unknown key")
        for key in ("position", "orientation"):
            if key not in data:
                raise ProblemError(f"{name}.{key}", "missing")
        return State(
            position=_vector(data["position"], 3, f"{name}.position"),
            orientation=_unit_quaternion(data["orientation"], f"{name}.orientation"),
            velocity=_vector(data.get("velocity", [0, 0, 0]), 3, f"{name}.velocity"),
            angular_velocity=_vector(data.get("angular_velocity", [0, 0, 0]), 3, f"{name}.angular_velocity"),
        )

    def as_vector(self) -> np.ndarray:
        """The 13-vector (r, v, q, w)."""
        return np.concatenate([self.position, self.velocity, self.orientation, self.angular_velocity])

    def to_dict(self) -> dict:
        return {
            "position": self.position.tolist(),
            "orientation": self.orientation.tolist(),
            "velocity": self.velocity.tolist(),
            "angular_velocity": self.angular_velocity.tolist(),
        }


@dataclass(frozen=True)
class PlanProblem:
    """One planning query. Build with :meth:`create` (validates) or :func:`load_problem`."""

    environment: Environment
    start: State
    goal: State  # goal velocity and rate are zero
    obstacles: tuple[Box, ...]
    limits: Limits
    horizon_s: float
    num_knots: int
    goal_position_tolerance: float = 0.01  # delta_goal, m (Euclidean)
    goal_attitude_tolerance: float = 0.01  # rad, rotation angle between terminal and goal attitude
    clearance: float = 0.05  # extra distance kept from keep-out boxes beyond the robot radius, m
    robot_radius: float = 0.26
    name: str = ""
    solver_overrides: Mapping[str, Any] = field(default_factory=dict)

    @property
    def robot(self) -> RobotModel:
        return self.environment.robot

    @property
    def dt(self) -> float:
        return self.horizon_s / self.num_knots

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.num_knots + 1) * self.dt

    @property
    def safe_distance(self) -> float:
        """Minimum signed distance from the robot centre to a keep-out box (radius + clearance)."""
        return self.robot_radius + self.clearance

    @staticmethod
    def create(environment: Environment, start: State, goal: State, obstacles: Sequence[Box] = (),
               limits: Limits | None = None, horizon_s: float | None = None,
               num_knots: int | None = None, time_step_s: float | None = None,
               goal_position_tolerance: float = 0.01, goal_attitude_tolerance: float = 0.01,
               clearance: float = 0.05, robot_radius: float | None = None, name: str = "",
               solver_overrides: Mapping[str, Any] | None = None,
               horizon_margin: float = 1.5) -> PlanProblem:
        """Validated constructor; fills the horizon and knot count by the documented rules."""
        limits = limits or environment.default_limits
        radius = environment.robot.radius if robot_radius is None else _positive(robot_radius, "robot_radius", True)
        clearance = _positive(clearance, "clearance", allow_zero=True)
        goal_position_tolerance = _positive(goal_position_tolerance, "goal_tolerance.position")
        goal_attitude_tolerance = _positive(goal_attitude_tolerance, "goal_tolerance.attitude")
        if len(obstacles) > MAX_OBSTACLES:
            raise ProblemError("obstacles", f"at most {MAX_OBSTACLES} keep-out boxes are supported, got {len(obstacles)}")
        if np.any(goal.velocity != 0) or np.any(goal.angular_velocity != 0):
            raise ProblemError("goal.velocity", "the goal is a rest state: velocity and angular_velocity must be zero")
        _check_state(environment, start, "start", radius)
        _check_state(environment, goal, "goal", radius)
        if np.linalg.norm(start.velocity) > limits.v_max * (1 + 1e-9):
            raise ProblemError("start.velocity", f"speed {np.linalg.norm(start.velocity):.4g} m/s exceeds v_max {limits.v_max:.4g}")
        if np.linalg.norm(start.angular_velocity) > limits.w_max * (1 + 1e-9):
            raise ProblemError("start.angular_velocity",
                               f"rate {np.linalg.norm(start.angular_velocity):.4g} rad/s exceeds w_max {limits.w_max:.4g}")
        for i, box in enumerate(obstacles):
            for label, state in (("start", start), ("goal", goal)):
                sd, _ = box.signed_distance(state.position)
                if sd < radius + clearance:
                    raise ProblemError(f"{label}.position", f"within {radius + clearance:.3g} m of keep-out obstacles[{i}] "
                                       f"(signed distance {float(sd):.3g} m): the {label} collides")
        if horizon_s is None:
            horizon_s = default_horizon(start, goal, limits, environment.robot, obstacles, radius + clearance, horizon_margin)
        horizon_s = _positive(horizon_s, "horizon_s")
        if num_knots is None:
            num_knots = 100 if time_step_s is None else math.ceil(horizon_s / _positive(time_step_s, "time_step_s") - 1e-9)
        if isinstance(num_knots, bool) or not isinstance(num_knots, (int, np.integer)) or not MIN_KNOTS <= num_knots <= MAX_KNOTS:
            raise ProblemError("num_knots", f"must be an integer in [{MIN_KNOTS}, {MAX_KNOTS}], got {num_knots!r}")
        return PlanProblem(environment=environment, start=start, goal=goal, obstacles=tuple(obstacles),
                           limits=limits, horizon_s=float(horizon_s), num_knots=int(num_knots),
                           goal_position_tolerance=goal_position_tolerance,
                           goal_attitude_tolerance=goal_attitude_tolerance, clearance=clearance,
                           robot_radius=radius, name=name, solver_overrides=dict(solver_overrides or {}))

    def with_knots(self, num_knots: int) -> PlanProblem:
        return replace(self, num_knots=int(num_knots))

    def to_dict(self) -> dict:
        """The problem-file form of this problem (round-trips through :func:`problem_from_dict`)."""
        lim = self.limits
        robot = self.robot
        return {
            "name": self.name,
            "environment": self.environment.name,
            "start": self.start.to_dict(),
            "goal": {"position": self.goal.position.tolist(), "orientation": self.goal.orientation.tolist()},
            "obstacles": [b.to_dict() for b in self.obstacles],
            "limits": {"v_max": lim.v_max, "w_max": lim.w_max, "f_max": lim.f_max, "m_max": lim.m_max},
            "horizon_s": self.horizon_s,
            "num_knots": self.num_knots,
            "goal_tolerance": {"position": self.goal_position_tolerance, "attitude": self.goal_attitude_tolerance},
            "robot": {"radius": self.robot_radius, "clearance": self.clearance, "mass": robot.mass,
                      "inertia": robot.inertia.tolist()},
            "solver": dict(self.solver_overrides),
        }


def _check_state(env: Environment, state: State, label: str, radius: float) -> None:
    if not env.keep_in.contains(state.position, margin=radius):
        raise ProblemError(f"{label}.position", f"{state.position.tolist()} is outside the keep-in zone of '{env.name}' "
                           f"{env.keep_in.lo.tolist()}..{env.keep_in.hi.tolist()} shrunk by the robot radius {radius} m")
    if env.planar:
        if abs(state.position[2] - env.plane_z) > 1e-3:
            raise ProblemError(f"{label}.position", f"planar environment '{env.name}': z must be {env.plane_z}, got {state.position[2]}")
        if np.linalg.norm(state.orientation[:2]) > 1e-3:
            raise ProblemError(f"{label}.orientation", f"planar environment '{env.name}': only yaw is free (qx = qy = 0)")
        if abs(state.velocity[2]) > 1e-9 or np.any(np.abs(state.angular_velocity[:2]) > 1e-9):
            raise ProblemError(f"{label}.velocity", f"planar environment '{env.name}': vz, wx and wy must be zero")


def trapezoid_time(distance: float, v_max: float, a_max: float) -> float:
    """Shortest time to move ``distance`` from rest to rest under speed and acceleration limits."""
    if distance <= 0:
        return 0.0
    if distance >= v_max * v_max / a_max:
        return distance / v_max + v_max / a_max
    return 2.0 * math.sqrt(distance / a_max)


def default_horizon(start: State, goal: State, limits: Limits, robot: RobotModel,
                    obstacles: Sequence[Box] = (), safe_distance: float = 0.31, margin: float = 1.5) -> float:
    """The horizon rule: ``margin`` times the slower of the translation and rotation trapezoids.

    The path length adds, for each keep-out box that the inflated straight line crosses, its
    largest side plus twice the safe distance (a detour estimate). Rounded up to 0.5 s, at least 5 s.
    """
    delta = goal.position - start.position
    length = float(np.linalg.norm(delta))
    for box in obstacles:
        if _segment_hits_box(start.position, goal.position, box.inflated(safe_distance)):
            length += float(np.max(box.size)) + 2 * safe_distance
    t_trans = trapezoid_time(length, limits.v_max, limits.f_max / robot.mass)
    angle = float(angle_between(start.orientation, goal.orientation))
    t_rot = trapezoid_time(angle, limits.w_max, limits.m_max / float(np.max(robot.inertia)))
    t = margin * max(t_trans, t_rot)
    return max(5.0, math.ceil(2.0 * t) / 2.0)


def _segment_hits_box(a: np.ndarray, b: np.ndarray, box: Box) -> bool:
    """Slab test: does the segment a-b intersect the box?"""
    d = b - a
    t0, t1 = 0.0, 1.0
    for i in range(3):
        if abs(d[i]) < 1e-12:
            if a[i] < box.lo[i] or a[i] > box.hi[i]:
                return False
            continue
        ta, tb = (box.lo[i] - a[i]) / d[i], (box.hi[i] - a[i]) / d[i]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        if t0 > t1:
            return False
    return True


# ----------------------------------------------------------------------------- files

_ENV_CACHE: dict[str, Environment] = {}


def environment_from_dict(data: Mapping[str, Any], source: str = "environment") -> Environment:
    """Environment from its YAML mapping (see ``config/environments/*.yaml``)."""
    try:
        robot_d = data["robot"]
        robot = RobotModel(name=str(robot_d.get("name", data["name"])),
                           mass=_positive(robot_d["mass"], f"{source}.robot.mass"),
                           inertia=_vector(robot_d["inertia"], 3, f"{source}.robot.inertia"),
                           radius=_positive(robot_d["radius"], f"{source}.robot.radius"))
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
        from planner_scp.resources import config_dir

        path = config_dir() / "environments" / f"{key}.yaml"
        if not path.exists():
            known = sorted(p.stem for p in path.parent.glob("*.yaml"))
            raise ProblemError("environment", f"unknown environment '{key}' (known: {', '.join(known)})")
    env = environment_from_dict(read_mapping(path, "environment"), source=path.stem)
    _ENV_CACHE[key] = env
    return env


def read_mapping(path: str | Path, field_name: str) -> Mapping[str, Any]:
    """The top-level mapping of a YAML or JSON file; ProblemError(field_name) if unreadable,
    not UTF-8, malformed or not a mapping. Problem, environment, zone and mission files use it."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ProblemError(field_name, f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ProblemError(field_name, f"{path} is not a UTF-8 text file") from None
    try:
        if Path(path).suffix.lower() == ".json":
            data = json.loads(text)
        else:
            from planner_scp.yaml_load import safe_load

            data = safe_load(text)
    except Exception as exc:  # noqa: BLE001 - malformed YAML/JSON: report the parser's message
        raise ProblemError(field_name, f"{path} is not valid {'JSON' if str(path).endswith('.json') else 'YAML'}: "
                           f"{str(exc).splitlines()[0]}") from None
    if not isinstance(data, Mapping):
        raise ProblemError(field_name, f"{path} must contain a mapping at top level")
    _check_keys(data, field_name, path)
    return data


def _check_keys(node: Any, where: str, path: str | Path) -> None:
    """Every mapping key in the file is a string (YAML also allows null, numbers, lists: ``? : 1``)."""
    if isinstance(node, Mapping):
        for key, value in node.items():
            if not isinstance(key, str):
                raise ProblemError(where, f"{path}: key {key!r} is not a string")
            _check_keys(value, f"{where}.{key}", path)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _check_keys(value, f"{where}[{i}]", path)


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
        limits = Limits(**{k: _positive(lim_d.get(k, getattr(limits, k)), f"limits.{k}") for k in allowed})
    tol = data.get("goal_tolerance") or {}
    robot_d = data.get("robot") or {}
    if set(robot_d) - {"radius", "clearance", "mass", "inertia"}:
        raise ProblemError(f"robot.{min(set(robot_d) - {'radius', 'clearance', 'mass', 'inertia'})}", "unknown key")
    if "mass" in robot_d or "inertia" in robot_d:
        robot = replace(env.robot,
                        mass=_positive(robot_d.get("mass", env.robot.mass), "robot.mass"),
                        inertia=_vector(robot_d.get("inertia", env.robot.inertia), 3, "robot.inertia"))
        if np.any(robot.inertia <= 0):
            raise ProblemError("robot.inertia", "principal moments must be positive")
        env = replace(env, robot=robot)
    num_knots = data.get("num_knots")
    if num_knots is not None and (isinstance(num_knots, bool) or not isinstance(num_knots, int)):
        raise ProblemError("num_knots", f"must be an integer, got {num_knots!r}")
    solver = data.get("solver") or {}
    if not isinstance(solver, Mapping):
        raise ProblemError("solver", "expected a mapping of GustoConfig overrides")
    from planner_scp.gusto import GustoConfig

    GustoConfig().with_overrides(solver, field_prefix="solver")  # validates names and values now
    return PlanProblem.create(
        env, start, goal, obstacles, limits=limits,
        horizon_s=data.get("horizon_s"), num_knots=num_knots, time_step_s=data.get("time_step_s"),
        goal_position_tolerance=tol.get("position", 0.01), goal_attitude_tolerance=tol.get("attitude", 0.01),
        clearance=robot_d.get("clearance", 0.05), robot_radius=robot_d.get("radius"),
        name=str(data.get("name", "")), solver_overrides=solver,
        horizon_margin=_positive(data.get("horizon_margin", 1.5), "horizon_margin"),
    )


def load_problem(path: str | Path) -> PlanProblem:
    """Load and validate a problem file (YAML or JSON)."""
    return problem_from_dict(read_mapping(Path(path), "problem"))
