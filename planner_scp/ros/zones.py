"""Keep-in / keep-out zone geometry shared by the planner node and the choreographer's validator (no ROS).

Astrobee's zones are boxes: the keep-in is the *union* of its keep-in boxes (26 on the ISS, the JEM
being boxes 7 and 8), and the robot's sphere, inflated as Astrobee's mapper inflates it
(``robot_radius`` 0.28 m + ``collision_distance`` 0.02 m = 0.30 m), must stay inside that union
and out of every keep-out box. One module answers both questions, so that the planner plans
against exactly what the validator checks:

* :func:`complement_boxes`: the part of a box *not* covered by the union, as disjoint boxes (the
  union's "notches"); :func:`sphere_in_union` is the exact keep-in test built on it;
* :func:`check_positions`: the validator's verdict on sampled positions (first keep-out / keep-in
  violation, exact distances);
* :func:`planning_zones`: what one plan from ``start`` to ``goal`` gets: a convex keep-in box (the
  keep-in box that holds both ends, else the part of the union's bounding box around the move)
  plus the notches of the union inside it and the keep-out zones that reach into it, as keep-out
  boxes, with the ones that matter for the move (near its straight line) apart from the rest, so
  the QP carries as few obstacle rows as it can and the node can fall back to all of them.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner_scp.core.problem import Box

#: Astrobee's zone inflation: the mapper's robot_radius 0.28 m + collision_distance 0.02 m.
ASTROBEE_ZONE_INFLATION_M = 0.30
#: The validator's resampling rate (Astrobee: 10 Hz).
VALIDATION_RATE_HZ = 10.0


def _key(boxes: Sequence[Box]) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(b.lo.tolist()) + tuple(b.hi.tolist()) for b in boxes)


def _box(lo: Sequence[float], hi: Sequence[float]) -> Box:
    lo_a, hi_a = np.array(lo, float), np.array(hi, float)
    lo_a.setflags(write=False)
    hi_a.setflags(write=False)
    return Box(lo_a, hi_a)


@functools.lru_cache(maxsize=256)
def _complement(boxes: tuple[tuple[float, ...], ...], within: tuple[float, ...]) -> tuple[Box, ...]:
    lo_w, hi_w = np.array(within[:3]), np.array(within[3:])
    axes = []
    for a in range(3):
        cuts = {lo_w[a], hi_w[a]}
        for b in boxes:
            for v in (b[a], b[a + 3]):
                if lo_w[a] < v < hi_w[a]:
                    cuts.add(v)
        axes.append(np.array(sorted(cuts)))
    centres = [0.5 * (ax[1:] + ax[:-1]) for ax in axes]
    cx, cy, cz = np.meshgrid(*centres, indexing="ij")
    covered = np.zeros(cx.shape, dtype=bool)
    for b in boxes:
        covered |= ((cx >= b[0]) & (cx <= b[3]) & (cy >= b[1]) & (cy <= b[4]) & (cz >= b[2]) & (cz <= b[5]))
    free = ~covered
    out = []
    # greedy merge of the free cells into disjoint boxes: grow along x, then y, then z
    while True:
        idx = np.argwhere(free)
        if idx.size == 0:
            break
        i, j, k = idx[0]
        i2 = i
        while i2 + 1 < free.shape[0] and free[i2 + 1, j, k]:
            i2 += 1
        j2 = j
        while j2 + 1 < free.shape[1] and free[i:i2 + 1, j2 + 1, k].all():
            j2 += 1
        k2 = k
        while k2 + 1 < free.shape[2] and free[i:i2 + 1, j:j2 + 1, k2 + 1].all():
            k2 += 1
        free[i:i2 + 1, j:j2 + 1, k:k2 + 1] = False
        out.append(_box([axes[0][i], axes[1][j], axes[2][k]], [axes[0][i2 + 1], axes[1][j2 + 1], axes[2][k2 + 1]]))
    return tuple(out)


def bounding_box(boxes: Sequence[Box]) -> Box:
    """The smallest box holding ``boxes``."""
    return _box(np.min([b.lo for b in boxes], axis=0), np.max([b.hi for b in boxes], axis=0))


def complement_boxes(keep_in: Sequence[Box], within: Box | None = None) -> tuple[Box, ...]:
    """``within`` (default: the bounding box of ``keep_in``) minus the union of ``keep_in``, as disjoint boxes."""
    if not keep_in:
        return () if within is None else (within,)
    within = within or bounding_box(keep_in)
    return _complement(_key(keep_in), tuple(within.lo.tolist()) + tuple(within.hi.tolist()))


def box_distances(points: np.ndarray, boxes: Sequence[Box]) -> np.ndarray:
    """Euclidean distance (M, B) from each point to each box (0 inside)."""
    p = np.asarray(points, float).reshape(-1, 3)
    if not boxes:
        return np.zeros((p.shape[0], 0))
    lo = np.array([b.lo for b in boxes])
    hi = np.array([b.hi for b in boxes])
    d = np.maximum(np.maximum(lo[None] - p[:, None], 0.0), p[:, None] - hi[None])
    return np.linalg.norm(d, axis=2)


def sphere_in_union(points: np.ndarray, keep_in: Sequence[Box], radius: float) -> np.ndarray:
    """Whether the sphere of ``radius`` around each point lies inside the union of ``keep_in`` (exact)."""
    p = np.asarray(points, float).reshape(-1, 3)
    if not keep_in:
        return np.zeros(p.shape[0], dtype=bool)
    bbox = bounding_box(keep_in)
    ok = bbox.contains(p, margin=radius)
    notches = complement_boxes(keep_in, bbox)
    if notches and ok.any():
        ok &= np.all(box_distances(p, notches) >= radius - 1e-12, axis=1)
    return ok


@dataclass(frozen=True)
class ZoneViolation:
    """The first sample that breaks a zone: its index, the zone kind and name, the distance found."""

    index: int
    kind: str  # "keep_out" | "keep_in"
    name: str
    distance: float  # keep_out: distance from the box; keep_in: nan


def check_positions(points: np.ndarray, keep_in: Sequence[Box], keep_out: Sequence[Box], radius: float,
                    keep_out_names: Sequence[str] = ()) -> ZoneViolation | None:
    """The earliest sample within ``radius`` of a keep-out box or whose sphere leaves the keep-in union."""
    p = np.asarray(points, float).reshape(-1, 3)
    first: ZoneViolation | None = None
    if keep_out:
        d = box_distances(p, keep_out)
        bad = d < radius
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size:
            k = int(rows[0])
            j = int(np.argmax(bad[k]))
            name = keep_out_names[j] if j < len(keep_out_names) else f"keepout_{j}"
            first = ZoneViolation(k, "keep_out", name, float(d[k, j]))
    outside = np.flatnonzero(~sphere_in_union(p, keep_in, radius))
    if outside.size and (first is None or outside[0] < first.index):
        first = ZoneViolation(int(outside[0]), "keep_in", "keep-in", float("nan"))
    return first


def resample_times(t: np.ndarray, rate_hz: float = VALIDATION_RATE_HZ) -> np.ndarray:
    """Every ``1 / rate_hz`` from the first setpoint time, plus every setpoint time, sorted and unique."""
    t = np.asarray(t, float)
    grid = np.arange(t[0], t[-1], 1.0 / rate_hz)
    return np.unique(np.concatenate([grid, t]))


@dataclass(frozen=True)
class PlanningZones:
    """The zones of one plan: a convex keep-in box and keep-out boxes (see :func:`planning_zones`)."""

    keep_in: Box  # shrunk so that the planner's own margin (robot radius) keeps the inflation from the walls
    keep_outs: tuple[Box, ...]  # the ones near the move (first plan)
    other_keep_outs: tuple[Box, ...]  # the rest inside the keep-in box (fallback plan)
    names: tuple[str, ...]  # of keep_outs, then other_keep_outs
    notches: int  # how many of all the keep-outs are notches of the keep-in union

    @property
    def all_keep_outs(self) -> tuple[Box, ...]:
        return self.keep_outs + self.other_keep_outs


def _segment_distance(a: np.ndarray, b: np.ndarray, boxes: Sequence[Box], samples: int = 65) -> np.ndarray:
    s = np.linspace(0.0, 1.0, samples)[:, None]
    return np.min(box_distances(a + s * (b - a), boxes), axis=0) if boxes else np.zeros(0)


def _overlaps(a: Box, b: Box) -> bool:
    return bool(np.all(a.lo < b.hi) and np.all(b.lo < a.hi))


def planning_zones(keep_in: Sequence[Box], keep_out: Sequence[Box], start: np.ndarray, goal: np.ndarray,
                   inflation: float, robot_radius: float, safe_distance: float, corridor_margin: float = 1.0,
                   relevance_margin: float = 0.5, keep_out_names: Sequence[str] = ()) -> PlanningZones | None:
    """The convex keep-in box and the keep-out boxes of one plan from ``start`` to ``goal`` (None: no keep-in).

    * keep-in box: the keep-in zone holding both ends with ``inflation`` to spare, else the bounding
      box of the keep-in zones, cut to the move's corridor (the box around start and goal grown by
      ``corridor_margin``); shrunk by ``inflation - robot_radius`` so that the planner, which keeps
      ``robot_radius`` (+ 1 cm) from the walls, keeps the validator's ``inflation``;
    * keep-outs: the notches of the keep-in union inside that box and the keep-out zones reaching
      into it, grown by ``inflation - safe_distance`` where the planner's own keep-out margin
      (``safe_distance`` = radius + clearance) is smaller than the inflation; a keep-out zone wholly
      outside the box is farther than the inflation from any planned point and is left out;
    * the keep-outs within ``relevance_margin`` of the straight start-goal segment (distance beyond the
      inflation) come first (``keep_outs``), the others apart (``other_keep_outs``).
    """
    if not keep_in:
        return None
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    region = next((b for b in keep_in if b.contains(start, inflation) and b.contains(goal, inflation)), None)
    if region is None:
        corridor = _box(np.minimum(start, goal) - corridor_margin, np.maximum(start, goal) + corridor_margin)
        bbox = bounding_box(keep_in)
        lo, hi = np.maximum(bbox.lo, corridor.lo), np.minimum(bbox.hi, corridor.hi)
        region = _box(lo, hi) if np.all(hi > lo) else bbox
    shrink = max(0.0, inflation - robot_radius)
    grow = max(0.0, inflation - safe_distance)
    inner = _box(region.lo + shrink, region.hi - shrink) if np.all(region.hi - region.lo > 2 * shrink) else region
    notches = [b for b in complement_boxes(keep_in, region)]
    zones = [(b, keep_out_names[i] if i < len(keep_out_names) else f"keepout_{i}")
             for i, b in enumerate(keep_out) if _overlaps(b.inflated(inflation), region)]
    boxes = [(b, f"keep-in notch {i}") for i, b in enumerate(notches)] + zones
    boxes = [(b.inflated(grow) if grow > 0 else b, name) for b, name in boxes]
    near_d = _segment_distance(start, goal, [b for b, _ in boxes])
    near = [bn for bn, d in zip(boxes, near_d) if d < inflation + relevance_margin]
    far = [bn for bn, d in zip(boxes, near_d) if d >= inflation + relevance_margin]
    return PlanningZones(inner, tuple(b for b, _ in near), tuple(b for b, _ in far),
                         tuple(n for _, n in near + far), len(notches))
