"""Linearised keep-out constraints ``sd(r) >= d_safe`` for a spherical robot and box obstacles.

For a reference point outside a box the linearisation is the tangent of the (convex) distance
function. For points *inside* a box the signed distance is the maximum of the six face-plane
distances, and any one of those planes is a valid (conservative) linearisation, since every
face plane under-estimates the signed distance of a convex set. Picking each knot's nearest
face makes a straight initial guess through a thin wall push half its knots one way and half
the other, and GuSTO stalls; so for the knots inside a box we pick *one* face for all of
them: not the faces where the reference path enters and leaves the box, and among the rest
the one needing the smallest total push. This is the "consistent exit face" rule.
"""

from __future__ import annotations

import numpy as np

from planner_scp.core.problem import Box, PlanProblem

_NORMALS = np.concatenate([-np.eye(3), np.eye(3)])  # faces 0..2: lo side, 3..5: hi side


def _plane_distance(box: Box, r: np.ndarray) -> np.ndarray:
    """Signed distance of points ``r`` (K,3) to each of the six face planes (K,6), positive outside."""
    return np.concatenate([box.lo - r, r - box.hi], axis=1)


def _crossing_faces(box: Box, a: np.ndarray, b: np.ndarray) -> set[int]:
    """Faces through which the segment a->b enters and leaves the box (slab test)."""
    d = b - a
    faces: set[int] = set()
    t_in, t_out, f_in, f_out = -np.inf, np.inf, None, None
    for i in range(3):
        if abs(d[i]) < 1e-12:
            continue
        ta, tb = (box.lo[i] - a[i]) / d[i], (box.hi[i] - a[i]) / d[i]
        near, far = (i, i + 3) if d[i] > 0 else (i + 3, i)
        t_near, t_far = min(ta, tb), max(ta, tb)
        if t_near > t_in:
            t_in, f_in = t_near, near
        if t_far < t_out:
            t_out, f_out = t_far, far
    for f in (f_in, f_out):
        if f is not None:
            faces.add(f)
    return faces


def linearize_keepouts(problem: PlanProblem, r_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance values and gradients at ``r_ref`` (K,3) for every keep-out box: (K,n), (K,n,3)."""
    K, n = r_ref.shape[0], len(problem.keep_outs)
    sd = np.zeros((K, n))
    grad = np.zeros((K, n, 3))
    planar = problem.environment.planar
    for j, box in enumerate(problem.keep_outs):
        sd[:, j], grad[:, j] = box.signed_distance(r_ref)
        inside = np.flatnonzero(sd[:, j] < 0)
        if inside.size == 0:
            continue
        first, last = inside[0], inside[-1]
        a = r_ref[max(first - 1, 0)] if first > 0 else problem.start.position
        b = r_ref[min(last + 1, K - 1)]
        excluded = _crossing_faces(box, a, b)
        if planar:
            excluded |= {2, 5}
        planes = _plane_distance(box, r_ref[inside])
        push = np.sum(np.maximum(problem.safe_distance - planes, 0.0), axis=0)
        candidates = [f for f in range(6) if f not in excluded]
        if not candidates:
            continue
        face = min(candidates, key=lambda f: push[f])
        sd[inside, j] = planes[:, face]
        grad[inside, j] = _NORMALS[face]
    return sd, grad
