"""The network's 20-number input: start pose (7), goal pose (7), obstacle box (6).

Layout (``FEATURE_NAMES``), all in the world frame, SI units:

* ``0:3``   start position ``r0``;
* ``3:7``   start attitude ``q0`` (xyzw), sign chosen so that ``qw >= 0``;
* ``7:10``  goal position ``r1``;
* ``10:14`` goal attitude ``q1`` (xyzw), sign chosen so that ``q0 . q1 >= 0`` (same hemisphere as
  the start: a quaternion and its negative are the same attitude, and without this rule the
  target would jump between two signs for nearly identical problems);
* ``14:17`` obstacle centre, ``17:20`` obstacle size (full side lengths, ``max - min``).

**No-obstacle sentinel**: centre = the environment's sampling origin (``sampling.origin`` of the
environment file), size = ``(0, 0, 0)``. Every real obstacle has positive sides (the training
range starts at 0.1-0.15 m), so a zero size is unambiguous. With several obstacles the MLP sees
one: the box that the start-goal segment passes closest to (deepest inside, when it crosses).

``start_sign`` is the sign applied to ``q0``; a predicted attitude path is multiplied by it again
so that it starts at the problem's own ``q0``.
"""

from __future__ import annotations

import numpy as np

from planner_scp.core.problem import Box, PlanProblem

NUM_FEATURES = 20
FEATURE_NAMES = ("r0x", "r0y", "r0z", "q0x", "q0y", "q0z", "q0w", "r1x", "r1y", "r1z", "q1x", "q1y", "q1z", "q1w",
                 "obs_cx", "obs_cy", "obs_cz", "obs_sx", "obs_sy", "obs_sz")
NO_OBSTACLE = "centre = environment sampling origin, size = (0, 0, 0)"


def _segment_box_distance(a: np.ndarray, b: np.ndarray, box: Box, samples: int = 33) -> float:
    """Smallest signed distance from the segment a-b to the box (sampled; negative inside)."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    sd, _ = box.signed_distance(a + s * (b - a))
    return float(np.min(sd))


def relevant_obstacle(problem: PlanProblem) -> Box | None:
    """The keep-out box the MLP is told about: the one nearest the straight start-goal line."""
    if not problem.obstacles:
        return None
    a, b = problem.start.position, problem.goal.position
    return min(problem.obstacles, key=lambda box: _segment_box_distance(a, b, box))


def sampling_origin(problem: PlanProblem) -> np.ndarray:
    """Where the no-obstacle sentinel sits: the environment's sampling origin, else the keep-in centre."""
    origin = problem.environment.sampling.get("origin") if problem.environment.sampling else None
    return np.asarray(origin, float) if origin is not None else problem.environment.keep_in.center


def encode(problem: PlanProblem) -> tuple[np.ndarray, float]:
    """``(features (20,), start_sign)`` of a problem (see the module docstring for the layout)."""
    q0 = np.asarray(problem.start.orientation, float)
    sign = 1.0 if q0[3] >= 0 else -1.0
    q0 = sign * q0
    q1 = np.asarray(problem.goal.orientation, float)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    box = relevant_obstacle(problem)
    if box is None:
        obs = np.concatenate([sampling_origin(problem), np.zeros(3)])
    else:
        obs = np.concatenate([box.center, box.size])
    feats = np.concatenate([problem.start.position, q0, problem.goal.position, q1, obs])
    return feats, sign
