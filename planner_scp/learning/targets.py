"""Training targets: a solved trajectory in time-normalised, start-relative units, and back.

The network predicts the cubic coefficients (:mod:`planner_scp.learning.polyfit`) of the
trajectory written in the normalised time ``tau = t / T``:

* position relative to the start, ``r - r0`` (removes the 11 m ISS offset from the targets);
* velocity ``v T`` (= dr/dtau) and body rate ``w T`` (= dtheta/dtau);
* attitude ``s q`` with ``s`` the start sign of :func:`planner_scp.learning.features.encode`;
* force ``F T^2 / m`` (= d2r/dtau2) and moment ``M T^2 / J`` per body axis.

Written this way a trajectory does not depend on the horizon ``T`` (which the default rule
rounds to 0.5 s steps: a discontinuous function of the input the MLP would otherwise have to
learn) nor on the robot's mass and inertia, and the warm start can be replayed on any horizon:
the inverse map uses the plan's own ``T``, mass and inertia.
"""

from __future__ import annotations

import numpy as np

from planner_scp.dynamics import NU, NX, Q, R, V, W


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
