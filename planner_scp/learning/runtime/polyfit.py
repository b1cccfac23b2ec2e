"""Cubic polynomial targets: trajectory <-> 76 coefficients (paper eqs. for x_t and u_t, p = 3).

Each of the 13 state and 6 control dimensions is fitted, by least squares, with a cubic in
*normalised* time ``tau = t / T`` in [0, 1] (``T`` the horizon), so that one coefficient vector
describes the trajectory independently of the knot count N and of the time step; the warm start
evaluates it on any grid.

Layout of the 76-vector (``COEFFICIENT_LAYOUT`` documents it in the model sidecar): dimension-major,
``c[4 * d + j]`` is the coefficient of ``tau**j`` for dimension ``d``, where ``d`` = 0..12 are the
state components ``r(3) v(3) q(4, xyzw) w(3)`` and ``d`` = 13..18 the controls ``F(3) M(3)``.
States are sampled at the knots ``tau_k = k / N`` (k = 0..N); controls, held over
``[t_k, t_{k+1})``, at the interval midpoints ``tau = (k + 1/2) / N`` (k = 0..N-1), which is
where a piecewise-constant signal is best represented by a smooth one.
"""

from __future__ import annotations

import numpy as np

DEGREE = 3
NUM_POWERS = DEGREE + 1
STATE_DIMS = 13
CONTROL_DIMS = 6
NUM_DIMS = STATE_DIMS + CONTROL_DIMS
NUM_COEFFICIENTS = NUM_DIMS * NUM_POWERS  # 76

STATE_NAMES = ("rx", "ry", "rz", "vx", "vy", "vz", "qx", "qy", "qz", "qw", "wx", "wy", "wz")
CONTROL_NAMES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
COEFFICIENT_LAYOUT = {
    "order": "dimension-major: c[4*d + j] multiplies tau**j of dimension d",
    "tau": "t / horizon in [0, 1]; states at knots k/N, controls at interval midpoints (k+1/2)/N",
    "dimensions": list(STATE_NAMES + CONTROL_NAMES),
    "degree": DEGREE,
}


def vandermonde(tau: np.ndarray) -> np.ndarray:
    """Matrix ``[tau**0 .. tau**3]`` of shape (len(tau), 4)."""
    tau = np.asarray(tau, dtype=float)
    return tau[:, None] ** np.arange(NUM_POWERS)


def state_tau(num_knots: int) -> np.ndarray:
    """Normalised times of the N + 1 knots."""
    return np.arange(num_knots + 1) / num_knots


def control_tau(num_knots: int) -> np.ndarray:
    """Normalised times of the N interval midpoints (where the held controls are sampled)."""
    return (np.arange(num_knots) + 0.5) / num_knots


def _fit(values: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Least-squares cubic coefficients (..., dims, 4) of ``values`` (..., len(tau), dims)."""
    pinv = np.linalg.pinv(vandermonde(tau))  # (4, K): the same for every trajectory of one N
    return np.einsum("jk,...kd->...dj", pinv, values)


def fit(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Coefficients (..., 76) of states ``x`` (..., N+1, 13) and controls ``u`` (..., N, 6)."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    n = u.shape[-2]
    if x.shape[-2] != n + 1 or x.shape[-1] != STATE_DIMS or u.shape[-1] != CONTROL_DIMS:
        raise ValueError(f"expected x (..., N+1, 13) and u (..., N, 6), got {x.shape} and {u.shape}")
    cx = _fit(x, state_tau(n))
    cu = _fit(u, control_tau(n))
    coeffs = np.concatenate([cx, cu], axis=-2)  # (..., 19, 4)
    return coeffs.reshape(*coeffs.shape[:-2], NUM_COEFFICIENTS)


def evaluate(coeffs: np.ndarray, num_knots: int) -> tuple[np.ndarray, np.ndarray]:
    """States (..., N+1, 13) and controls (..., N, 6) of coefficients (..., 76) on an N-interval grid."""
    c = np.asarray(coeffs, dtype=float).reshape(*np.shape(coeffs)[:-1], NUM_DIMS, NUM_POWERS)
    x = np.einsum("kj,...dj->...kd", vandermonde(state_tau(num_knots)), c[..., :STATE_DIMS, :])
    u = np.einsum("kj,...dj->...kd", vandermonde(control_tau(num_knots)), c[..., STATE_DIMS:, :])
    return x, u


def evaluate_at(coeffs: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """All 19 dimensions (..., len(tau), 19) at arbitrary normalised times ``tau``."""
    c = np.asarray(coeffs, dtype=float).reshape(*np.shape(coeffs)[:-1], NUM_DIMS, NUM_POWERS)
    return np.einsum("kj,...dj->...kd", vandermonde(np.asarray(tau, dtype=float)), c)
