"""Seeded problem sampler with the paper's distributions and category labels.

Start and goal positions are uniform in the environment's sampling workspace, attitudes
uniform over SO(3) (planar environments: uniform yaw), velocities zero. Categories:

* ``TransOnly``      goal attitude = start attitude, no obstacle;
* ``Trans+RotOnly``  independent attitudes, no obstacle;
* ``Obs_Seen``       one axis-aligned box, size uniform in the environment's training range,
                     centre within ``obstacle_offset_max`` of the workspace origin; in half of the
                     problems (``SEEN_ON_PATH_SHARE``) placed across the start-goal segment, where the
                     start and goal pass the origin's neighbourhood (the ISS session's obstacle legs:
                     a box a robot must go around, not one it passes by);
* ``Obs_OOD``        evaluation only: a box 1.3-1.8x larger than the largest training size, or
                     centred 1-1.6x ``obstacle_offset_max`` away from the origin;
* ``Obs_Multi``      two or three boxes of the training size range (for the obstacle-set model,
                     :mod:`planner_scp.learning.runtime.set_model`): each box is, with equal chance, placed
                     as in ``Obs_Seen`` or across the start-goal segment (centre at 20-80 % of the
                     way, offset by N(0, 0.3 m) per axis, or 0.1 m for the first box so that at
                     least one is likely to be in the way). ``CATEGORIES`` keeps the paper's four;
                     ``ALL_CATEGORIES`` adds this one (appended, so the random streams of the
                     others are unchanged).

Harder evaluation-only sets of issue 6, ISS only (``HARD_CATEGORIES``; :func:`hard_problem`), with
start and goal at least 1 m apart and attitudes uniform over SO(3):

* ``Obs_Line``  one training-size box centred at 25-75 % of the straight line (offset N(0, 5 cm));
* ``Obs_2``, ``Obs_3``  two or three boxes: the first as in ``Obs_Line``, the others at 15-85 % of the
                        line offset by N(0, 35 cm); all sizes uniform in the training range;
* ``Long``      a traverse of the JEM's length (start at y in [-9.2, -8.4], goal at y in [-3.6, -2.8])
                with one box on the line as in ``Obs_Line``.

Samples whose start or goal collides with the obstacle (closer than radius + clearance) are
redrawn. The same ``(environment, category, seed, index)`` always gives the same problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box, Environment, PlanProblem, State
from planner_scp.core.quaternion import yaw_quaternion
from planner_scp.files.environment import load_environment

CATEGORIES = ("TransOnly", "Trans+RotOnly", "Obs_Seen", "Obs_OOD")
#: share of the Obs_Seen problems whose box is drawn across the straight start-goal segment
SEEN_ON_PATH_SHARE = 0.5
TRAIN_CATEGORIES = ("TransOnly", "Trans+RotOnly", "Obs_Seen")
#: categories beyond the paper's (training data for the obstacle-set model)
EXTRA_CATEGORIES = ("Obs_Multi",)
ALL_CATEGORIES = CATEGORIES + EXTRA_CATEGORIES
#: issue 6's harder held-out sets (evaluation only, ISS only; their own random streams)
HARD_CATEGORIES = ("Obs_Line", "Obs_2", "Obs_3", "Long")
HARD_ENVIRONMENT = "iss"
_HARD_OBSTACLES = {"Obs_Line": 1, "Obs_2": 2, "Obs_3": 3, "Long": 1}


@dataclass(frozen=True)
class Sample:
    problem: PlanProblem
    category: str
    index: int
    seed: int


def random_quaternion(rng: np.random.Generator, planar: bool) -> np.ndarray:
    """Uniform over SO(3) (Shoemake), or uniform yaw when planar; scalar-last."""
    if planar:
        return yaw_quaternion(rng.uniform(-np.pi, np.pi))
    u1, u2, u3 = rng.uniform(size=3)
    q = np.array([np.sqrt(1 - u1) * np.sin(2 * np.pi * u2), np.sqrt(1 - u1) * np.cos(2 * np.pi * u2),
                  np.sqrt(u1) * np.sin(2 * np.pi * u3), np.sqrt(u1) * np.cos(2 * np.pi * u3)])
    return q if q[3] >= 0 else -q


def _obstacle(env: Environment, rng: np.random.Generator, ood: bool) -> Box:
    s = env.sampling
    smin, smax = np.asarray(s["obstacle_size_min"], float), np.asarray(s["obstacle_size_max"], float)
    origin = np.asarray(s["origin"], float)
    reach = float(s["obstacle_offset_max"])
    planar = env.planar
    kind = rng.integers(2) if ood else -1
    if kind == 0:  # larger than anything in training
        size = smax * rng.uniform(1.3, 1.8, size=3)
        offset_r = reach * rng.uniform(0, 1) ** (1 / 3)
    else:
        size = rng.uniform(smin, smax)
        offset_r = reach * (rng.uniform(1.0, 1.6) if kind == 1 else rng.uniform(0, 1) ** (1 / 3))
    direction = rng.normal(size=3)
    if planar:
        direction[2] = 0.0
        size[2] = smax[2]
    direction /= np.linalg.norm(direction)
    center = origin + offset_r * direction
    # keep the box inside the keep-in zone
    center = np.clip(center, env.keep_in.lo + size / 2, env.keep_in.hi - size / 2)
    return Box(center - size / 2, center + size / 2)


def _path_obstacle(env: Environment, rng: np.random.Generator, p0: np.ndarray, p1: np.ndarray) -> Box | None:
    """A training-size box across the start-goal segment (``Obs_Seen``'s on-path half): centre at 30-70 %
    of the way, offset N(0, 5 cm) per axis; None where that centre is beyond ``obstacle_offset_max`` of
    the sampling origin (the box then is placed as the other half's are)."""
    s = env.sampling
    smin, smax = np.asarray(s["obstacle_size_min"], float), np.asarray(s["obstacle_size_max"], float)
    size = rng.uniform(smin, smax)
    center = p0 + rng.uniform(0.3, 0.7) * (p1 - p0) + rng.normal(scale=0.05, size=3)
    origin = np.asarray(s["origin"], float)
    if env.planar:
        center[2] = origin[2]
        size[2] = smax[2]
    if np.linalg.norm(center - origin) > float(s["obstacle_offset_max"]):
        return None
    center = np.clip(center, env.keep_in.lo + size / 2, env.keep_in.hi - size / 2)
    return Box(center - size / 2, center + size / 2)


def _line_obstacle(env: Environment, rng: np.random.Generator, p0: np.ndarray, p1: np.ndarray, j: int) -> Box:
    """A training-size box near the start-goal segment (``Obs_Multi``; the first one closer to it)."""
    s = env.sampling
    smin, smax = np.asarray(s["obstacle_size_min"], float), np.asarray(s["obstacle_size_max"], float)
    size = rng.uniform(smin, smax)
    center = p0 + rng.uniform(0.2, 0.8) * (p1 - p0) + rng.normal(scale=0.1 if j == 0 else 0.3, size=3)
    if env.planar:
        center[2] = p0[2]
        size[2] = smax[2]
    center = np.clip(center, env.keep_in.lo + size / 2, env.keep_in.hi - size / 2)
    return Box(center - size / 2, center + size / 2)


def sample_problem(env: Environment | str, category: str, seed: int, index: int, num_knots: int = 50,
                   max_tries: int = 1000) -> Sample:
    """The ``index``-th problem of ``category`` for ``seed`` (reproducible, independent of order)."""
    if isinstance(env, str):
        env = load_environment(env)
    if category in HARD_CATEGORIES:
        return Sample(hard_problem(env, category, seed, index, num_knots), category, index, seed)
    if category not in ALL_CATEGORIES:
        known = ", ".join(ALL_CATEGORIES + HARD_CATEGORIES)
        raise ProblemError("category", f"unknown category '{category}' (known: {known})")
    rng = np.random.default_rng([seed, ALL_CATEGORIES.index(category), index, sum(map(ord, env.name))])
    ws = env.sampling["workspace"]
    lo, hi = np.asarray(ws["min"], float), np.asarray(ws["max"], float)
    radius = env.robot.radius
    for _ in range(max_tries):
        p0, p1 = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if np.linalg.norm(p1 - p0) < 0.2:
            continue
        q0 = random_quaternion(rng, env.planar)
        q1 = q0.copy() if category == "TransOnly" else random_quaternion(rng, env.planar)
        obstacles = []
        if category == "Obs_Multi":
            obstacles = [_line_obstacle(env, rng, p0, p1, j) if rng.uniform() < 0.5 else _obstacle(env, rng, ood=False)
                         for j in range(int(rng.integers(2, 4)))]
        elif category.startswith("Obs"):
            if category == "Obs_Seen" and rng.uniform() < SEEN_ON_PATH_SHARE:
                box = _path_obstacle(env, rng, p0, p1)
                obstacles = [box if box is not None else _obstacle(env, rng, ood=False)]
            else:
                obstacles = [_obstacle(env, rng, ood=category == "Obs_OOD")]
        try:
            problem = PlanProblem.create(env, State(p0, q0), State(p1, q1), obstacles, num_knots=num_knots,
                                         robot_radius=radius, name=f"{env.name}-{category}-{seed}-{index}")
        except ProblemError:
            continue  # start or goal collides, or leaves the keep-in zone: redraw
        return Sample(problem, category, index, seed)
    raise RuntimeError(f"could not sample a valid {category} problem in {env.name} after {max_tries} tries")


def hard_problem(env: Environment | str, category: str, seed: int, index: int, num_knots: int = 50,
                 max_tries: int = 2000) -> PlanProblem:
    """The ``index``-th problem of a harder set (``HARD_CATEGORIES``; see the module docstring)."""
    if isinstance(env, str):
        env = load_environment(env)
    if category not in HARD_CATEGORIES:
        raise ProblemError("category", f"'{category}' is not a harder set (known: {', '.join(HARD_CATEGORIES)})")
    if env.name != HARD_ENVIRONMENT:
        raise ProblemError("category", f"'{category}' is defined for the {HARD_ENVIRONMENT} environment only, "
                                       f"not {env.name}")
    rng = np.random.default_rng([seed, HARD_CATEGORIES.index(category), index, 77])
    ws = env.sampling["workspace"]
    lo, hi = np.asarray(ws["min"], float), np.asarray(ws["max"], float)
    smin, smax = np.asarray(env.sampling["obstacle_size_min"]), np.asarray(env.sampling["obstacle_size_max"])
    for _ in range(max_tries):
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if category == "Long":
            a[1], b[1] = rng.uniform(-9.2, -8.4), rng.uniform(-3.6, -2.8)
        if np.linalg.norm(b - a) < 1.0:
            continue
        boxes = []
        for j in range(_HARD_OBSTACLES[category]):
            s = rng.uniform(0.25, 0.75) if j == 0 else rng.uniform(0.15, 0.85)
            c = a + s * (b - a) + rng.normal(scale=0.05 if j == 0 else 0.35, size=3)
            size = rng.uniform(smin, smax)
            boxes.append(Box(c - size / 2, c + size / 2))
        q0, q1 = _unit_quaternion(rng), _unit_quaternion(rng)
        try:
            return PlanProblem.create(env, State(a, q0), State(b, q1), boxes, num_knots=num_knots,
                                      name=f"{env.name}-{category}-{seed}-{index}")
        except ProblemError:
            continue
    raise RuntimeError(f"could not sample a valid {category} problem in {env.name} after {max_tries} tries")


def _unit_quaternion(rng: np.random.Generator) -> np.ndarray:
    """A normalised Gaussian 4-vector, scalar part >= 0 (uniform over SO(3) too; the harder sets' stream)."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def sample_set(env: Environment | str, categories: tuple[str, ...], per_category: int, seed: int,
               num_knots: int = 50, start_index: int = 0) -> list[Sample]:
    return [sample_problem(env, c, seed, i, num_knots) for c in categories
            for i in range(start_index, start_index + per_category)]
