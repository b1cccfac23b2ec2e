"""How far a primal-dual start is from the QP's solution, in OSQP's own terms.

:func:`kkt_residual` is the larger of the primal residual, the dual residual and the complementarity
mismatch, each over the tolerance OSQP's termination test would grant it there, so 1 means "OSQP
would accept this point as the solution". The subproblem uses it to choose among candidate starts
(the guess with estimated multipliers, the Newton point, the last iterate): whichever is nearest to
satisfying the QP's KKT conditions starts ADMM, so a better guess never starts the solver worse. A
Newton point at most ``ACCEPTED`` ends ADMM at its first termination check, as no start can do
better, so the subproblem then skips the costly candidates (the multiplier estimates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

#: a start whose :func:`kkt_residual` is at most this is one OSQP accepts at its first termination check:
#: no other candidate can start ADMM better, so the subproblem computes none after it
ACCEPTED = 1.0


@dataclass(frozen=True)
class Tolerance:
    """OSQP's termination tolerances and its step size ``rho`` (the complementarity term's scale)."""

    eps_abs: float
    eps_rel: float
    rho: float


def kkt_residual(a: sp.spmatrix, P: sp.spmatrix, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 z: np.ndarray, y: np.ndarray, tol: Tolerance) -> float:
    """max(primal, dual, complementarity residual) of ``(z, y)``, each over OSQP's tolerance there.

    Primal: the distance of ``A z`` from ``[l, u]``. Dual: ``|P z + q + A^T y|``. Complementarity: a
    multiplier on a row that is off the bound it points at (``y > 0`` needs ``A z = u``, ``y < 0``
    needs ``A z = l``) is what ADMM's first projection undoes: the mismatch is ``min(|y| / rho, d)``
    with ``d`` the distance to that bound. Not finite for a non-finite point.
    """
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(y))):
        return np.inf
    az = a @ z
    proj = np.clip(az, lower, upper)
    primal_scale = tol.eps_abs + tol.eps_rel * max(float(np.max(np.abs(az))), float(np.max(np.abs(proj))))
    primal = float(np.max(np.abs(az - proj)))
    pz, aty = P @ z, a.T @ y
    dual_scale = tol.eps_abs + tol.eps_rel * max(float(np.max(np.abs(pz))), float(np.max(np.abs(aty))),
                                                 float(np.max(np.abs(q))))
    dual = float(np.max(np.abs(pz + q + aty)))
    off_upper = np.where(y > 0, np.minimum(y / tol.rho, np.maximum(upper - az, 0.0)), 0.0)
    off_lower = np.where(y < 0, np.minimum(-y / tol.rho, np.maximum(az - lower, 0.0)), 0.0)
    complementarity = float(np.max(np.maximum(off_upper, off_lower)))
    return max(primal / primal_scale, dual / dual_scale, complementarity / primal_scale)
