"""A geometric initial guess: a collision-free path around the keep-out boxes, time-parametrised.

The boxes are all the plan keeps out of (``PlanProblem.keep_outs``): the virtual obstacles and the zone
keep-outs near the move (Astrobee's keep-out zones, the notches of the keep-in union), so that a path
never threads a gap between an obstacle and a zone that is narrower than the safe distance each side.

Path: the straight line when it clears every box inflated by the safe distance; otherwise the
shortest path on a grid over the keep-in box (scipy's Dijkstra on the free cells, 26-connected,
8 on the planar table), shortened by line-of-sight pruning. A second path, :func:`pushed_waypoints`,
keeps the straight line and pushes its blocked stretch out of each box through one face. Timing:
the rest-to-rest cubic (minimum-energy) profile along the path's arc length over the problem's
horizon; the attitude follows the slerp on the same profile. Velocities, rates, forces and
moments are the exact derivatives of that motion, so the guess is dynamically consistent (up to
the corners of the path).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from planner_scp.core.dynamics import NU, NX, Q, R, V, W
from planner_scp.core.problem import Box, PlanProblem
from planner_scp.core.quaternion import conjugate, multiply, normalize
from planner_scp.core.trajectory import Trajectory

GRID_RESOLUTION = 0.1  # m
MAX_CELLS = 400_000
#: how far beyond the safe distance the pushed path runs (m): a few millimetres, so that rounding
#: and the 1 cm sampling of :func:`segment_is_free` never put it on the boundary
PUSH_MARGIN = 0.005
PUSH_SAMPLES = 400  # points along the straight line that are pushed
PUSH_PASSES = 4  # rounds over the boxes: a push out of one box may land in another


def segment_is_free(a: np.ndarray, b: np.ndarray, boxes: list[Box], clearance: float, step: float = 0.01) -> bool:
    """Whether every point of segment a-b keeps a true signed distance >= ``clearance`` from the boxes."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return all(np.min(box.signed_distance(pts)[0]) >= clearance for box in boxes)


def grid_path(problem: PlanProblem, resolution: float = GRID_RESOLUTION) -> np.ndarray | None:
    """Waypoints (M, 3) of a shortest grid path from start to goal around the boxes, or None."""
    env = problem.environment
    lo = env.keep_in.lo + problem.robot_radius
    hi = env.keep_in.hi - problem.robot_radius
    if env.planar:
        lo, hi = lo.copy(), hi.copy()
        lo[2] = hi[2] = env.plane_z
    shape = np.maximum(np.floor((hi - lo) / resolution).astype(int) + 1, 1)
    if np.prod(shape) > MAX_CELLS:
        resolution *= (np.prod(shape) / MAX_CELLS) ** (1 / 3)
        shape = np.maximum(np.floor((hi - lo) / resolution).astype(int) + 1, 1)
    axes = [lo[i] + resolution * np.arange(shape[i]) for i in range(3)]
    centers = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    free = np.ones(len(centers), bool)
    for box in problem.keep_outs:
        sd, _ = box.signed_distance(centers)
        free &= sd >= problem.safe_distance + 0.5 * np.sqrt(3.0) * resolution  # every grid edge stays clear
    idx = np.arange(len(centers)).reshape(shape)
    rows, cols, weights = [], [], []
    offsets = [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) > (0, 0, 0)]
    for off in offsets:
        if env.planar and off[2] != 0:
            continue
        src = idx[tuple(slice(max(0, -o), shape[d] - max(0, o)) for d, o in enumerate(off))].ravel()
        dst = idx[tuple(slice(max(0, o), shape[d] - max(0, -o)) for d, o in enumerate(off))].ravel()
        ok = free[src] & free[dst]
        rows.append(src[ok])
        cols.append(dst[ok])
        weights.append(np.full(ok.sum(), resolution * np.linalg.norm(off)))
    graph = sp.coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(len(centers), len(centers))).tocsr()
    free_ids = np.flatnonzero(free)
    if free_ids.size == 0:
        return None
    start = free_ids[np.argmin(np.linalg.norm(centers[free_ids] - problem.start.position, axis=1))]
    goal = free_ids[np.argmin(np.linalg.norm(centers[free_ids] - problem.goal.position, axis=1))]
    dist, pred = dijkstra(graph, directed=False, indices=start, return_predecessors=True)
    if not np.isfinite(dist[goal]):
        return None
    chain = [goal]
    while chain[-1] != start:
        chain.append(pred[chain[-1]])
    cells = centers[chain[::-1]]
    return np.vstack([problem.start.position, cells, problem.goal.position])


def shortcut(points: np.ndarray, boxes: list[Box], clearance: float) -> np.ndarray:
    """Greedy line-of-sight pruning: keep a waypoint only where the direct segment is blocked."""
    out = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not segment_is_free(points[i], points[j], boxes, clearance):
            j -= 1
        out.append(points[j])
        i = j
    return np.asarray(out)


def waypoints(problem: PlanProblem) -> np.ndarray:
    """Collision-free waypoints from start to goal (the straight line when it is free)."""
    boxes, clearance = list(problem.keep_outs), problem.safe_distance
    a, b = problem.start.position, problem.goal.position
    if segment_is_free(a, b, boxes, clearance):
        return np.vstack([a, b])
    path = grid_path(problem)
    if path is None:
        return np.vstack([a, b])
    return shortcut(path, boxes, clearance)


def pushed_waypoints(problem: PlanProblem) -> np.ndarray | None:
    """The straight line with its stretch inside each inflated box pushed out through one face.

    Per box, the face (within the keep-in box) that needs the least summed push of the line's
    points inside and leaves the line clear of that box; those points, and their neighbours on
    either side, move onto that face's plane. Why: from the straight line GuSTO's first QP pushes
    the knots inside a box out along the signed distance's gradient, through the faces, and often
    reaches a cheaper local optimum than the grid's shortest way around; this path starts
    collision-free on that side. None when the straight line is clear (nothing to push) or the
    pushed line still crosses a box.
    """
    boxes, clearance = list(problem.keep_outs), problem.safe_distance
    a, b = problem.start.position, problem.goal.position
    if segment_is_free(a, b, boxes, clearance):
        return None
    env = problem.environment
    lo_k, hi_k = env.keep_in.lo + problem.robot_radius, env.keep_in.hi - problem.robot_radius
    axes = (0, 1) if env.planar else (0, 1, 2)
    pts = a + np.linspace(0.0, 1.0, PUSH_SAMPLES)[:, None] * (b - a)
    for _ in range(PUSH_PASSES):
        moved = False
        for box in boxes:
            inflated = box.inflated(clearance + PUSH_MARGIN)
            inside = inflated.contains(pts)
            if not inside.any():
                continue
            near = inside.copy()
            near[1:] |= inside[:-1]
            near[:-1] |= inside[1:]
            near[[0, -1]] = False  # the start and the goal stay where they are
            faces = sorted((float(np.abs(pts[inside, i] - plane).sum()), i, plane, side)
                           for i in axes for side, plane in ((-1, inflated.lo[i]), (1, inflated.hi[i]))
                           if lo_k[i] <= plane <= hi_k[i])
            # a face opposite the entry would cut through the box; one towards a keep-out the line
            # cleared would squeeze it into a gap narrower than the safe distance on both sides
            kept_clear = [box] + [o for o in boxes if o is not box and _polyline_is_free(pts, [o], clearance)]
            for _, i, plane, side in faces:
                trial = pts.copy()
                trial[near, i] = np.maximum(pts[near, i], plane) if side > 0 else np.minimum(pts[near, i], plane)
                if _polyline_is_free(trial, kept_clear, clearance):
                    pts, moved = trial, True
                    break
            else:
                return None
        if not moved:
            break
    if not _polyline_is_free(pts, boxes, clearance):
        return None
    return shortcut(_corners(pts), boxes, clearance)


def _polyline_is_free(points: np.ndarray, boxes: list[Box], clearance: float, step: float = 0.01) -> bool:
    """:func:`segment_is_free` for the whole polyline: samples every ``step`` of arc length and every vertex."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    at = np.union1d(np.linspace(0.0, arc[-1], max(2, int(np.ceil(arc[-1] / step)) + 1)), arc)
    samples = np.column_stack([np.interp(at, arc, points[:, i]) for i in range(3)])
    return all(np.min(box.signed_distance(samples)[0]) >= clearance for box in boxes)


def _corners(points: np.ndarray) -> np.ndarray:
    """The polyline's end points and the points where its direction changes."""
    seg = np.diff(points, axis=0)
    seg = seg / np.maximum(np.linalg.norm(seg, axis=1, keepdims=True), 1e-12)
    turn = np.linalg.norm(seg[1:] - seg[:-1], axis=1) > 1e-9
    return np.vstack([points[0], points[1:-1][turn], points[-1]])


def _rest_to_rest(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, ds/dtau, d2s/dtau2 of the cubic 3 t^2 - 2 t^3: the minimum-energy rest-to-rest profile
    of a double integrator (the optimum of a straight, unconstrained move under our cost)."""
    s = 3 * tau**2 - 2 * tau**3
    ds = 6 * tau - 6 * tau**2
    dds = 6 - 12 * tau
    return s, ds, dds


def timed_trajectory(problem: PlanProblem, points: np.ndarray) -> Trajectory:
    """Rest-to-rest cubic timing along the polyline ``points`` and slerped attitude over the horizon."""
    t = problem.times
    T = problem.horizon_s
    tau = t / T
    s, ds, dds = _rest_to_rest(tau)
    seg = np.diff(points, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    keep = seg_len > 1e-9
    seg, seg_len = seg[keep], seg_len[keep]
    x = np.zeros((t.size, NX))
    u = np.zeros((problem.num_knots, NU))
    if seg_len.size:
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        total = cum[-1]
        arc = s * total
        k = np.clip(np.searchsorted(cum, arc, side="right") - 1, 0, seg_len.size - 1)
        direction = seg[k] / seg_len[k, None]
        x[:, R] = points[0] + np.concatenate([np.zeros((1, 3)), np.cumsum(seg, axis=0)])[k] + \
            (arc - cum[k])[:, None] * direction
        x[:, V] = (total * ds / T)[:, None] * direction
        acc = (total * dds / T**2)[:, None] * direction
        u[:, 0:3] = problem.robot.mass * acc[:-1]
    q0, q1 = problem.start.orientation, problem.goal.orientation
    if np.dot(q0, q1) < 0:
        q1 = -q1
    rel = multiply(conjugate(q0), q1)
    angle = 2 * np.arctan2(np.linalg.norm(rel[:3]), rel[3])
    axis = rel[:3] / np.linalg.norm(rel[:3]) if angle > 1e-9 else np.array([1.0, 0.0, 0.0])
    half = 0.5 * angle * s
    delta = np.column_stack([np.sin(half)[:, None] * axis, np.cos(half)])
    x[:, Q] = normalize(multiply(q0, delta))
    w = (angle * ds / T)[:, None] * axis
    dw = (angle * dds / T**2)[:, None] * axis
    x[:, W] = w
    J = problem.robot.inertia
    u[:, 3:6] = (J * dw + np.cross(w, J * w))[:-1]
    if problem.environment.planar:
        x[:, 2] = problem.environment.plane_z
    x[0] = problem.start.as_vector()
    return Trajectory(t=t, x=x, u=u)


def geometric_guess(problem: PlanProblem) -> Trajectory:
    """The geometric initial guess of this module (registered as ``geometric``)."""
    return timed_trajectory(problem, waypoints(problem))


def pushed_guess(problem: PlanProblem) -> Trajectory | None:
    """:func:`pushed_waypoints`, timed like the geometric guess; None where there is no such path."""
    points = pushed_waypoints(problem)
    return None if points is None else timed_trajectory(problem, points)
