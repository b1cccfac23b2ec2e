"""The fixed polytopes of the subproblem: the norm-limit directions and the goal ball's inscribed polytope.

The terminal position constraint ``||r_N - r_goal|| <= delta`` is a 26-face polytope inscribed in the
ball (``BALL_DIRECTIONS`` with the bounds scaled by ``BALL_INSCRIBED``); more directions fit the ball
better but cost OSQP iterations (docs/solver.md). The norm limits use the cube (``NORM_DIRECTIONS``)
plus a tangent plane at the reference, which is exact at convergence.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

#: unit directions of the fixed part of the norm polytope (the cube); with the tangent row at the
#: reference this is exact at convergence, and faster than adding the cube diagonals
NORM_DIRECTIONS = np.eye(3)


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` nearly uniform unit vectors (the Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])


def inscribed_factor(directions: np.ndarray, samples: int = 20000) -> float:
    """cos of the covering angle (estimated from ``samples`` seeded random directions, with a 5 % margin):
    scaling the bounds by it puts the polytope ``{p : directions p <= 1}`` inside the unit ball."""
    rng = np.random.default_rng(0)
    v = rng.normal(size=(samples, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    cover = np.arccos(np.clip(np.max(v @ directions.T, axis=1), -1, 1)).max()
    return float(np.cos(cover * 1.05))


#: directions of the terminal position polytope
BALL_DIRECTIONS = fibonacci_sphere(26)
#: ``inscribed_factor(BALL_DIRECTIONS)``, stored (its Monte Carlo estimate is not run at import;
#: ``test_qp_layout`` recomputes it): the polytope keeps 85 % of the ball's radius
BALL_INSCRIBED = 0.8468614710496548


def polytope_vertices(directions: np.ndarray, free_axes: tuple[int, ...] = (0, 1, 2)) -> np.ndarray:
    """Vertices of ``{p : directions @ p <= 1}`` with the axes not in ``free_axes`` fixed at zero,
    as points in 3-D: every subset of ``len(free_axes)`` rows that meets in one point inside."""
    d = directions[:, list(free_axes)]
    combos = np.array(list(combinations(range(d.shape[0]), d.shape[1])))
    systems = d[combos]
    regular = np.abs(np.linalg.det(systems)) > 1e-9
    points = np.linalg.solve(systems[regular], np.ones((int(regular.sum()), d.shape[1], 1)))[..., 0]
    points = points[np.all(points @ d.T <= 1.0 + 1e-9, axis=1)]
    points = np.unique(np.round(points, 12), axis=0)
    out = np.zeros((points.shape[0], 3))
    out[:, list(free_axes)] = points
    return out


#: vertices of the unit goal polytope ``{p : BALL_DIRECTIONS p <= 1}``, and of its cross-section at
#: zero height (a planar robot, whose terminal height is fixed at the goal's)
BALL_VERTICES = polytope_vertices(BALL_DIRECTIONS)
BALL_VERTICES_PLANAR = polytope_vertices(BALL_DIRECTIONS, (0, 1))
