"""The Astrobee trajectory problem: robot, environment, limits, start, goal, obstacles, horizon.

Everything here is immutable and validated on construction: a bad value raises
:class:`ProblemError` naming the offending field, so nothing downstream (the QP, the node,
the mission runner) ever sees NaN, a non-unit quaternion or a goal inside an obstacle.

Conventions (see the README): SI units, world frame, quaternions scalar-last
``(qx, qy, qz, qw)`` body-to-world, angular velocity in the body frame.
"""


from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from planner_scp.core.errors import ProblemError, check_positive, check_unit_quaternion, check_vector
from planner_scp.core.quaternion import angle_between

#: Knot-count limits the planner accepts (the flight used N = 800).
MIN_KNOTS = 4
MAX_KNOTS = 2000
#: Most keep-out boxes one problem may carry.
MAX_OBSTACLES = 64
#: distance kept from the keep-in walls beyond the robot radius (relaxed where the start or goal is
#: closer): a plan that touches the wall exactly fails a validator that resamples it (choreographer)
KEEPIN_MARGIN = 0.01


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``[lo, hi]`` in the world frame."""

    lo: np.ndarray
    hi: np.ndarray

    @staticmethod
    def from_corners(a: Sequence[float], b: Sequence[float], name: str = "box") -> Box:
        """Box from two opposite corners in any order (Astrobee zones may come flipped)."""
        pa, pb = check_vector(a, 3, f"{name}.min"), check_vector(b, 3, f"{name}.max")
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
            v_max=check_positive(desired_vel, "limits.desired_vel"),
            w_max=check_positive(desired_omega, "limits.desired_omega"),
            f_max=robot.mass * check_positive(desired_accel, "limits.desired_accel"),
            m_max=float(np.min(robot.inertia)) * check_positive(desired_alpha, "limits.desired_alpha"),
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
            position=check_vector(data["position"], 3, f"{name}.position"),
            orientation=check_unit_quaternion(data["orientation"], f"{name}.orientation"),
            velocity=check_vector(data.get("velocity", [0, 0, 0]), 3, f"{name}.velocity"),
            angular_velocity=check_vector(data.get("angular_velocity", [0, 0, 0]), 3, f"{name}.angular_velocity"),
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
    #: static keep-out zones (Astrobee's zone file, the keep-in union's notches): avoided like ``obstacles``,
    #: but not the "obstacle" a learned guess is told about (that is ``obstacles``, the virtual ones)
    zone_keepouts: tuple[Box, ...] = ()

    @property
    def keep_outs(self) -> tuple[Box, ...]:
        """Every box the plan keeps ``safe_distance`` from: ``obstacles``, then ``zone_keepouts``."""
        return self.obstacles + self.zone_keepouts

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

    @property
    def position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The box the robot centre stays in: the keep-in shrunk by the radius and KEEPIN_MARGIN,
        widened where the start or goal lies closer to a wall (lo, hi; each (3,))."""
        keep = self.environment.keep_in
        ends = np.stack([self.start.position, self.goal.position])
        return (np.minimum(keep.lo + self.robot_radius + KEEPIN_MARGIN, ends.min(axis=0)),
                np.maximum(keep.hi - self.robot_radius - KEEPIN_MARGIN, ends.max(axis=0)))

    @staticmethod
    def create(environment: Environment, start: State, goal: State, obstacles: Sequence[Box] = (),
               limits: Limits | None = None, horizon_s: float | None = None,
               num_knots: int | None = None, time_step_s: float | None = None,
               goal_position_tolerance: float = 0.01, goal_attitude_tolerance: float = 0.01,
               clearance: float = 0.05, robot_radius: float | None = None, name: str = "",
               solver_overrides: Mapping[str, Any] | None = None,
               horizon_margin: float = 1.5, zone_keepouts: Sequence[Box] = ()) -> PlanProblem:
        """Validated constructor; fills the horizon and knot count by the documented rules."""
        limits = limits or environment.default_limits
        radius = environment.robot.radius if robot_radius is None else check_positive(robot_radius, "robot_radius", True)
        clearance = check_positive(clearance, "clearance", allow_zero=True)
        goal_position_tolerance = check_positive(goal_position_tolerance, "goal_tolerance.position")
        goal_attitude_tolerance = check_positive(goal_attitude_tolerance, "goal_tolerance.attitude")
        if len(obstacles) + len(zone_keepouts) > MAX_OBSTACLES:
            raise ProblemError("obstacles", f"at most {MAX_OBSTACLES} keep-out boxes are supported, "
                               f"got {len(obstacles) + len(zone_keepouts)}")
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
        horizon_s = check_positive(horizon_s, "horizon_s")
        if num_knots is None:
            num_knots = 100 if time_step_s is None else math.ceil(horizon_s / check_positive(time_step_s, "time_step_s") - 1e-9)
        if isinstance(num_knots, bool) or not isinstance(num_knots, (int, np.integer)) or not MIN_KNOTS <= num_knots <= MAX_KNOTS:
            raise ProblemError("num_knots", f"must be an integer in [{MIN_KNOTS}, {MAX_KNOTS}], got {num_knots!r}")
        return PlanProblem(environment=environment, start=start, goal=goal, obstacles=tuple(obstacles),
                           limits=limits, horizon_s=float(horizon_s), num_knots=int(num_knots),
                           goal_position_tolerance=goal_position_tolerance,
                           goal_attitude_tolerance=goal_attitude_tolerance, clearance=clearance,
                           robot_radius=radius, name=name, solver_overrides=dict(solver_overrides or {}),
                           zone_keepouts=tuple(zone_keepouts))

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
