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
PRIOR_NAME = "smoothstep-rest-to-rest/1"


def prior_coefficients(features: np.ndarray) -> np.ndarray:
    """Analytic rest-to-rest guess (..., 76) in target units, from the features (..., 20) alone.

    The minimum-energy rest-to-rest motion of a double integrator, ``r0 + d s(tau)`` with the
    smoothstep ``s = 3 tau^2 - 2 tau^3`` (velocity ``d s'``, force ``m d s''``, in normalised
    units ``d s``, ``d s'``, ``d s''``), and the same timing for the attitude: the chord from
    ``q0`` to ``q1`` (renormalised by the warm start) with body rate ``theta s' a`` and moment
    ``theta s'' a`` about the fixed body axis ``a`` of ``q0^* q1``. It is exact for an unlimited
    free translation; the network learns only what differs from it (obstacle detours, limits,
    attitude coupling), which is small and smooth, instead of re-deriving a linear map of its
    inputs to a precision of centimetres.
    """
    from planner_scp.core.quaternion import conjugate, multiply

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
    return c.reshape(f.shape[:-1] + (76,))
