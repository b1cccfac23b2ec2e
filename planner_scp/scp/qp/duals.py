"""Multiplier estimates: the OSQP duals that make a primal point as close to KKT-stationary as possible.

Without duals ADMM spends many iterations rediscovering the multipliers even from the exact solution
(docs/benchmarks.md), so the first QP of a plan and the QP after an accepted step start from these.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from planner_scp.scp.qp.assembly import QPValues
from planner_scp.scp.qp.layout import QPLayout

#: a row counts as active for the dual estimate within this (relative) distance of its bound
DUAL_ACTIVE_TOL = 1e-4
#: Tikhonov term of the dual least squares: A_act has dependent rows (a bound and a dynamics row
#: fixing the same x_0 component), and the minimum-norm split between them is what OSQP needs
DUAL_REGULARISATION = 1e-8


def row_activity(values: QPValues, az: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows that are equalities, and inequality rows at (or past) their upper / lower bound at
    ``A z = az`` within ``DUAL_ACTIVE_TOL``: the active set both starts of the first QP use."""
    lo, hi = values.l, values.u
    equality = (hi - lo) <= 1e-12 * (1.0 + np.abs(lo))
    tol = DUAL_ACTIVE_TOL * (1.0 + np.abs(az))
    return equality, ~equality & (az >= hi - tol), ~equality & (az <= lo + tol)


def estimate_duals(layout: QPLayout, values: QPValues, z: np.ndarray, passes: int = 3) -> np.ndarray:
    """Multipliers that make a primal point ``z`` (scaled) as close to KKT-stationary as possible.

    Rows that are equalities, or active or violated at ``z`` (within ``DUAL_ACTIVE_TOL``), get
    the least-squares solution of ``P z + q + A_act^T y = 0``; all other rows get zero
    (complementary slackness). A multiplier with the wrong sign for its bound (OSQP: ``y >= 0``
    at an upper bound, ``y <= 0`` at a lower one) drops its row and the system is solved again,
    at most ``passes`` times; leftover wrong signs are zeroed. At a KKT point of the QP this
    returns its multipliers; near one (a good guess), close to them. One sparse factorisation
    of ``A_act A_act^T`` per pass. A non-finite ``z`` gets zero multipliers.
    """
    if not np.all(np.isfinite(z)):
        return np.zeros(layout.n_rows)
    a = sp.csr_matrix(layout.matrix(values.vals))
    az = a @ z
    grad = values.P @ z + values.q
    equality, at_upper, at_lower = row_activity(values, az)
    active = equality | at_upper | at_lower
    y = np.zeros(layout.n_rows)
    for _ in range(passes):
        idx = np.flatnonzero(active)
        a_act = a[idx]
        gram = (a_act @ a_act.T + DUAL_REGULARISATION * sp.identity(idx.size)).tocsc()
        y[:] = 0.0
        y[idx] = spla.spsolve(gram, -(a_act @ grad))
        wrong = (at_upper & (y < 0)) | (at_lower & (y > 0))
        if not wrong.any():
            break
        active &= ~wrong
    y[(at_upper & (y < 0)) | (at_lower & (y > 0))] = 0.0
    if not np.all(np.isfinite(y)):
        y = np.zeros(layout.n_rows)
    return y
