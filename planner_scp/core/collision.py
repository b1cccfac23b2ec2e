"""Linearised keep-out constraints ``sd(r) >= d_safe`` for a spherical robot and box obstacles.

For a reference point outside a box the linearisation is the tangent of the (convex) distance
function. For points *inside* a box the signed distance is the maximum of the six face-plane
distances, and any one of those planes is a valid (conservative) linearisation, since every
face plane under-estimates the signed distance of a convex set. Picking each knot's nearest
face makes a straight initial guess through a thin wall push half its knots one way and half
the other, and GuSTO stalls; so for the knots inside a box we pick *one* face for all of
them. Where the reference path enters and leaves the box by opposite faces, a side face; where it
cuts a corner (in and out by adjacent faces), one of those two, round the corner it cuts (a side
face would send it the long way round, often into a dead end). Among those, faces with room beyond
their clearance plane come first, and of them the one needing the smallest push. A face has no room
where the keep-in ends, or another keep-out begins, before a path round it could keep its distance:
the QP cannot meet that plane without slack, and the exact penalty then presses the plan against the
wall while omega grows. Near-ties in the push (a path through a box's centre needs the same push to
every side) go to the face with more room. This is the "consistent exit face" rule.
"""

from __future__ import annotations

import numpy as np

from planner_scp.core.problem import Box, PlanProblem

_NORMALS = np.concatenate([-np.eye(3), np.eye(3)])  # faces 0..2: lo side, 3..5: hi side


def _plane_distance(box: Box, r: np.ndarray) -> np.ndarray:
    """Signed distance of points ``r`` (K,3) to each of the six face planes (K,6), positive outside."""
    return np.concatenate([box.lo - r, r - box.hi], axis=1)


def _crossing_faces(box: Box, a: np.ndarray, b: np.ndarray) -> set[int]:
    """Faces through which the segment a->b enters and leaves the box (slab test): none where the
    segment misses the box, only the entry (exit) face where it ends (starts) inside."""
    d = b - a
    t_in, t_out, f_in, f_out = -np.inf, np.inf, None, None
    for i in range(3):
        if abs(d[i]) < 1e-12:
            if not box.lo[i] <= a[i] <= box.hi[i]:
                return set()
            continue
        ta, tb = (box.lo[i] - a[i]) / d[i], (box.hi[i] - a[i]) / d[i]
        near, far = (i, i + 3) if d[i] > 0 else (i + 3, i)
        t_near, t_far = min(ta, tb), max(ta, tb)
        if t_near > t_in:
            t_in, f_in = t_near, near
        if t_far < t_out:
            t_out, f_out = t_far, far
    if t_in > t_out or t_out < 0.0 or t_in > 1.0:  # the segment misses the box
        return set()
    return {f for f, inside_end in ((f_in, t_in < 0.0), (f_out, t_out > 1.0)) if f is not None and not inside_end}


#: mean push per knot within which two faces tie (a path through a box's centre needs the same push to
#: every side); the tie goes to the face with more room, m
PUSH_TIE_M = 0.005


def _room(problem: PlanProblem, box: Box) -> np.ndarray:
    """Room beyond each face's clearance plane (``safe_distance`` out from the face) (6,): up to the
    position bounds, or to the clearance plane of another keep-out wholly beyond that face and across
    the box's footprint. Negative where a path round that face cannot keep its distances."""
    lo, hi = problem.position_bounds
    d = problem.safe_distance
    ceiling_lo, ceiling_hi = lo.copy(), hi.copy()
    for other in problem.keep_outs:
        if other is box:
            continue
        across = (other.lo < box.hi + d) & (other.hi > box.lo - d)  # overlaps the footprint, per axis
        for i in range(3):
            if across.sum() - across[i] < 2:  # not across the footprint in the other two axes
                continue
            if other.lo[i] >= box.hi[i]:  # wholly beyond the hi face
                ceiling_hi[i] = min(ceiling_hi[i], other.lo[i] - d)
            if other.hi[i] <= box.lo[i]:  # wholly beyond the lo face
                ceiling_lo[i] = max(ceiling_lo[i], other.hi[i] + d)
    return np.concatenate([(box.lo - d) - ceiling_lo, ceiling_hi - (box.hi + d)])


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
        crossing = _crossing_faces(box, a, b)
        allowed = [f for f in range(6) if not (planar and f in (2, 5))]  # a planar robot stays in its plane
        sides = [f for f in allowed if f not in crossing]
        # in and out by adjacent faces: the path cuts the corner between them
        corner = [f for f in allowed if f in crossing] if len({f % 3 for f in crossing}) == 2 else []
        planes = _plane_distance(box, r_ref[inside])
        push = np.sum(np.maximum(problem.safe_distance - planes, 0.0), axis=0)
        room = _room(problem, box)
        # round the corner the path cuts, else by a side face; with room beyond the face where one has it
        tiers = ([f for f in corner if room[f] >= 0.0], [f for f in sides if room[f] >= 0.0], corner, sides)
        candidates = next((t for t in tiers if t), [])
        if not candidates:
            continue
        mean_push = push / inside.size
        least = min(mean_push[f] for f in candidates)
        face = max((f for f in candidates if mean_push[f] <= least + PUSH_TIE_M), key=lambda f: room[f])
        sd[inside, j] = planes[:, face]
        grad[inside, j] = _NORMALS[face]
    return sd, grad
