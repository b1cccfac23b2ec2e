"""A geometric initial guess: a collision-free path around the keep-out boxes, time-parametrised.

Path: the straight line when it clears every box inflated by the safe distance; otherwise the
shortest path on a grid over the keep-in box (scipy's Dijkstra on the free cells, 26-connected,
8 on the planar table), shortened by line-of-sight pruning. Timing: the rest-to-rest cubic
(minimum-energy) profile along the path's arc length over the problem's horizon; the attitude follows the slerp
on the same profile. Velocities, rates, forces and moments are the exact derivatives of that
motion, so the guess is dynamically consistent (up to the corners of the path).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from planner_scp.dynamics import NU, NX, Q, R, V, W
from planner_scp.problem import Box, PlanProblem
from planner_scp.quaternion import conjugate, multiply, normalize
from planner_scp.trajectory import Trajectory

GRID_RESOLUTION = 0.1  # m
MAX_CELLS = 400_000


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
    for box in problem.obstacles:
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
    boxes, clearance = list(problem.obstacles), problem.safe_distance
    a, b = problem.start.position, problem.goal.position
    if segment_is_free(a, b, boxes, clearance):
        return np.vstack([a, b])
    path = grid_path(problem)
    if path is None:
        return np.vstack([a, b])
    return shortcut(path, boxes, clearance)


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
