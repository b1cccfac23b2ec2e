"""Training targets: a solved trajectory in time-normalised, start-relative units, and back.

The network predicts the cubic coefficients (:mod:`planner_scp.learning.runtime.polyfit`) of the
trajectory written in the normalised time ``tau = t / T``:

* position relative to the start, ``r - r0`` (removes the 11 m ISS offset from the targets);
* velocity ``v T`` (= dr/dtau) and body rate ``w T`` (= dtheta/dtau);
* attitude ``s q`` with ``s`` the start sign of :func:`planner_scp.learning.runtime.features.encode`;
* force ``F T^2 / m`` (= d2r/dtau2) and moment ``M T^2 / J`` per body axis.

Written this way a trajectory does not depend on the horizon ``T`` (which the default rule
rounds to 0.5 s steps: a discontinuous function of the input the MLP would otherwise have to
learn) nor on the robot's mass and inertia, and the warm start can be replayed on any horizon:
the inverse map uses the plan's own ``T``, mass and inertia.
"""

from __future__ import annotations

import numpy as np

from planner_scp.core.dynamics import NU, NX, Q, R, V, W


def to_normalised(x: np.ndarray, u: np.ndarray, start_position: np.ndarray, start_sign: np.ndarray | float,
                  horizon: np.ndarray | float, mass: np.ndarray | float,
                  inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Physical ``x`` (..., N+1, 13), ``u`` (..., N, 6) -> normalised units (same shapes)."""
    x, u = np.array(x, dtype=float), np.array(u, dtype=float)
    T = np.asarray(horizon, dtype=float)[..., None, None]
    m = np.asarray(mass, dtype=float)[..., None, None]
    J = np.asarray(inertia, dtype=float)[..., None, :]
    s = np.asarray(start_sign, dtype=float)[..., None, None]
    x[..., R] -= np.asarray(start_position, dtype=float)[..., None, :]
    x[..., V] *= T
    x[..., Q] *= s
    x[..., W] *= T
    u[..., 0:3] *= T ** 2 / m
    u[..., 3:6] *= T ** 2 / J
    return x, u


def from_normalised(xn: np.ndarray, un: np.ndarray, start_position: np.ndarray, start_sign: np.ndarray | float,
                    horizon: np.ndarray | float, mass: np.ndarray | float,
                    inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`to_normalised`."""
    x, u = np.array(xn, dtype=float), np.array(un, dtype=float)
    if x.shape[-1] != NX or u.shape[-1] != NU:
        raise ValueError(f"expected (..., 13) states and (..., 6) controls, got {x.shape} and {u.shape}")
    T = np.asarray(horizon, dtype=float)[..., None, None]
    m = np.asarray(mass, dtype=float)[..., None, None]
    J = np.asarray(inertia, dtype=float)[..., None, :]
    s = np.asarray(start_sign, dtype=float)[..., None, None]
    x[..., R] += np.asarray(start_position, dtype=float)[..., None, :]
    x[..., V] /= T
    x[..., Q] *= s
    x[..., W] /= T
    u[..., 0:3] *= m / T ** 2
    u[..., 3:6] *= J / T ** 2
    return x, u


#: cubic coefficients (tau^0..tau^3) of the smoothstep s = 3 tau^2 - 2 tau^3 and its derivatives
SMOOTHSTEP = np.array([0.0, 0.0, 3.0, -2.0])
SMOOTHSTEP_D1 = np.array([0.0, 6.0, -6.0, 0.0])
SMOOTHSTEP_D2 = np.array([6.0, -12.0, 0.0, 0.0])
#: the rest-to-rest hump b = 16 tau^2 (1 - tau)^2 (zero with its slope at both ends, 1 at mid-horizon): its
#: derivative and second derivative are cubics (exact here), b itself is a quartic and is stored as its
#: least-squares fit among the cubics with zero ends, (24 / 7) tau (1 - tau); the guess path's projection
#: onto the dynamics then recovers b from the exact velocity and force
HUMP = np.array([0.0, 24.0 / 7.0, -24.0 / 7.0, 0.0])
HUMP_D1 = np.array([0.0, 32.0, -96.0, 64.0])
HUMP_D2 = np.array([32.0, -192.0, 192.0, 0.0])

REST_TO_REST = "smoothstep-rest-to-rest/1"
DETOUR = "smoothstep-detour/1"
PRIORS = (REST_TO_REST, DETOUR)
PRIOR_NAME = DETOUR  # the MLP's prior; the obstacle-set model keeps REST_TO_REST (it reads the pose only)

#: how far from the named box the detour prior keeps the straight line: the default robot radius (0.26 m)
#: plus the default clearance (0.05 m) plus 5 mm; the features carry neither, and the network learns the rest
DETOUR_CLEARANCE = 0.315
DETOUR_SAMPLES = 33  # points along the straight line checked against the box


def detour_peak(features: np.ndarray) -> np.ndarray:
    """The detour prior's displacement at mid-horizon (..., 3): zero unless the straight line is blocked.

    Where the start-goal line passes within :data:`DETOUR_CLEARANCE` of the box the features name, the
    detour goes away from the box centre's offset from the line (perpendicular to the line; in the
    line's horizontal plane when start and goal are at one height, as on the granite table), which is
    the side cold GuSTO takes on most training problems, by the distance that takes the line's point
    nearest the centre out of the inflated box. With the centre on the line (offset under 1 mm) it goes
    through the face across the line that needs the least push. The displacement is applied as the
    rest-to-rest hump :data:`HUMP`.
    """
    f = np.asarray(features, dtype=float)
    r0, r1, centre, size = f[..., 0:3], f[..., 7:10], f[..., 14:17], f[..., 17:20]
    lo = centre - 0.5 * size - DETOUR_CLEARANCE
    hi = centre + 0.5 * size + DETOUR_CLEARANCE
    sigma = np.linspace(0.0, 1.0, DETOUR_SAMPLES)[:, None]
    pts = r0[..., None, :] + sigma * (r1 - r0)[..., None, :]  # (..., K, 3)
    inside = np.all((pts > lo[..., None, :]) & (pts < hi[..., None, :]), axis=-1)
    blocked = inside.any(axis=-1) & np.all(size > 0.0, axis=-1)  # the no-obstacle sentinel has zero size
    d = r1 - r0
    length2 = np.maximum(np.sum(d * d, axis=-1, keepdims=True), 1e-12)
    nearest = r0 + np.clip(np.sum((centre - r0) * d, axis=-1, keepdims=True) / length2, 0.0, 1.0) * d
    offset = centre - nearest
    offset -= np.sum(offset * d, axis=-1, keepdims=True) / length2 * d
    level = np.abs(d[..., 2]) < 1e-9
    offset[..., 2] = np.where(level, 0.0, offset[..., 2])
    # the fallback: the face with the least summed push of the blocked points (+x +y +z -x -y -z)
    push = np.concatenate([hi[..., None, :] - pts, pts - lo[..., None, :]], axis=-1) * inside[..., None]
    faces = push.sum(axis=-2)
    along = np.abs(d) > 0.7 * np.sqrt(length2)  # a face normal along the line does not take it around the box
    along[..., 2] |= level
    faces = np.where(np.concatenate([along, along], axis=-1), np.inf, faces)
    face = np.argmin(faces, axis=-1)
    fallback = np.zeros(f.shape[:-1] + (3,))
    np.put_along_axis(fallback, (face % 3)[..., None], np.where(face < 3, 1.0, -1.0)[..., None], axis=-1)
    norm = np.linalg.norm(offset, axis=-1, keepdims=True)
    direction = np.where(norm > 1e-3, -offset / np.maximum(norm, 1e-12), fallback)
    with np.errstate(divide="ignore", invalid="ignore"):  # where the ray from `nearest` leaves the box
        exits = np.where(direction > 1e-9, (hi - nearest) / direction,
                         np.where(direction < -1e-9, (lo - nearest) / direction, np.inf))
    distance = np.min(exits, axis=-1)
    distance = np.where(blocked & np.isfinite(distance), np.maximum(distance, 0.0), 0.0)
    return distance[..., None] * direction


def prior_coefficients(features: np.ndarray, name: str = PRIOR_NAME) -> np.ndarray:
    """Analytic guess (..., 76) in target units from the features alone: ``name`` one of :data:`PRIORS`.

    ``REST_TO_REST`` (reads the pose, the first 14 numbers): the minimum-energy rest-to-rest motion of
    a double integrator, ``r0 + d s(tau)`` with the smoothstep ``s = 3 tau^2 - 2 tau^3`` (velocity
    ``d s'``, force ``m d s''``, in normalised units ``d s``, ``d s'``, ``d s''``), and the same timing
    for the attitude: the chord from ``q0`` to ``q1`` (renormalised by the warm start) with body rate
    ``theta s' a`` and moment ``theta s'' a`` about the fixed body axis ``a`` of ``q0^* q1``. It is exact
    for an unlimited free translation.

    ``DETOUR`` adds :func:`detour_peak` times the rest-to-rest hump :data:`HUMP` to the position (and its
    derivatives to velocity and force), so that the analytic part already goes around the box that
    blocks the straight line. Why: which side a detour takes is a discontinuous function of the box's
    offset from the line, and a network trained with a squared loss on detours to both sides
    predicts their mean, through the box; on top of the detour prior it learns only a residual.
    """
    from planner_scp.core.quaternion import conjugate, multiply

    if name not in PRIORS:
        raise ValueError(f"unknown output prior {name!r} (known: {', '.join(PRIORS)})")
    f = np.asarray(features, dtype=float)
    r0, q0, r1, q1 = f[..., 0:3], f[..., 3:7], f[..., 7:10], f[..., 10:14]
    d = r1 - r0
    rel = multiply(conjugate(q0), q1)  # body-frame relative rotation (qw >= 0: features align the hemispheres)
    vn = np.linalg.norm(rel[..., :3], axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(vn, np.abs(rel[..., 3:4]))
    axis = np.where(vn > 1e-12, rel[..., :3] / np.maximum(vn, 1e-12), 0.0) * np.sign(rel[..., 3:4] + 1e-300)
    rot = theta * axis
    c = np.zeros(f.shape[:-1] + (19, 4))
    c[..., 0:3, :] = d[..., :, None] * SMOOTHSTEP
    c[..., 3:6, :] = d[..., :, None] * SMOOTHSTEP_D1
    c[..., 6:10, 0] = q0
    c[..., 6:10, :] += (q1 - q0)[..., :, None] * SMOOTHSTEP
    c[..., 10:13, :] = rot[..., :, None] * SMOOTHSTEP_D1
    c[..., 13:16, :] = d[..., :, None] * SMOOTHSTEP_D2
    c[..., 16:19, :] = rot[..., :, None] * SMOOTHSTEP_D2
    if name == DETOUR:
        if f.shape[-1] < 20:
            raise ValueError(f"the {DETOUR} prior needs the 20 features (the box), got {f.shape[-1]} numbers")
        peak = detour_peak(f)
        c[..., 0:3, :] += peak[..., :, None] * HUMP
        c[..., 3:6, :] += peak[..., :, None] * HUMP_D1
        c[..., 13:16, :] += peak[..., :, None] * HUMP_D2
    return c.reshape(f.shape[:-1] + (76,))
