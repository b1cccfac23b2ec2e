"""An interior-point solve of the subproblem (Clarabel), for the QPs OSQP leaves at its iteration cap.

From a straight line through a box, the first QPs of a plan are nearly linear programmes: the
keep-out slacks' exact penalty dominates a small quadratic cost and many knots sit on the keep-in
walls. ADMM converges slowly on such problems whatever rho, sigma, alpha or the scaling
(docs/benchmarks.md), while an interior-point method's iteration count hardly depends on the
conditioning. Clarabel (Rust, Apache-2.0, sparse LDL^T, from PyPI) is the fallback: ``GustoConfig(osqp_fallback="clarabel")``. OSQP stays the
solver of every QP and the one whose iterations are counted; the fallback only replaces the iterate
of a QP that stopped at ``osqp_max_iter`` (unsolved or inaccurate) with that QP's exact solution.

Clarabel solves ``min 1/2 z'Pz + q'z`` s.t. ``A z + s = b``, ``s`` in a product of cones; OSQP's
``l <= A z <= u`` becomes a zero cone for the equality rows and one nonnegative cone for the finite
sides of the others. Its multipliers come back in OSQP's convention (``y >= 0`` on a row at its upper
bound, ``y <= 0`` at its lower one, ``P z + q + A'y = 0``).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, replace
from types import ModuleType

import numpy as np
import scipy.sparse as sp

from planner_scp.core.errors import ProblemError

#: a bound beyond this is no bound (the assembly writes 1e30 for infinity)
INFINITE_BOUND = 1e19
#: rows whose bounds differ by less than this are equality rows
EQUALITY_GAP = 1e-12
#: most interior-point iterations of one fallback solve (Clarabel's own default)
MAX_ITERATIONS = 200


@dataclass(frozen=True)
class InteriorPointSolution:
    """Clarabel's answer to one QP, in the QP's (scaled) variables and OSQP's multiplier signs."""

    solved: bool
    status: str  # Clarabel's status, e.g. "Solved", "AlmostSolved", "MaxIterations"
    z: np.ndarray
    y: np.ndarray
    iterations: int
    objective: float


def require_clarabel() -> ModuleType:
    """The clarabel module, or a ProblemError naming ``osqp_fallback`` when it is not installed."""
    try:
        return importlib.import_module("clarabel")
    except ImportError as exc:
        raise ProblemError("osqp_fallback", "'clarabel' needs the clarabel package: "
                           "pip install 'planner_scp[ipm]' (or pip install clarabel)") from exc


def solve_interior_point(P: sp.spmatrix, q: np.ndarray, A: sp.spmatrix, l: np.ndarray,
                         u: np.ndarray, time_limit_s: float = math.inf) -> InteriorPointSolution:
    """Solve ``min 1/2 z'Pz + q'z`` s.t. ``l <= A z <= u`` with Clarabel (``P``: upper triangle or full),
    within ``time_limit_s``. Never raises on a solver failure: the answer is then not ``solved`` (and a
    QP with a NaN anywhere is not solved at all)."""
    clarabel = require_clarabel()
    A = sp.csr_matrix(A)
    m, n = A.shape
    unsolved = InteriorPointSolution(False, "NotSolved", np.full(n, np.nan), np.full(m, np.nan), 0, math.nan)
    if not all(np.all(np.isfinite(v)) for v in (q, l, u, A.data, sp.csc_matrix(P).data)):
        return replace(unsolved, status="NonFiniteData")
    if time_limit_s <= 0:
        return replace(unsolved, status="NoTimeLeft")
    equal = np.abs(u - l) < EQUALITY_GAP
    upper = ~equal & (u < INFINITE_BOUND)
    lower = ~equal & (l > -INFINITE_BOUND)
    rows_e, rows_u, rows_l = np.flatnonzero(equal), np.flatnonzero(upper), np.flatnonzero(lower)
    stacked = sp.vstack([A[rows_e], A[rows_u], -A[rows_l]]).tocsc()
    b = np.concatenate([l[rows_e], u[rows_u], -l[rows_l]])
    cones = [clarabel.ZeroConeT(rows_e.size), clarabel.NonnegativeConeT(rows_u.size + rows_l.size)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_iter = MAX_ITERATIONS
    settings.time_limit = float(time_limit_s)
    try:
        sol = clarabel.DefaultSolver(sp.triu(P, format="csc"), np.asarray(q, float), stacked, b, cones,
                                     settings).solve()
    except (ValueError, TypeError, RuntimeError, ArithmeticError) as exc:  # OSQP's iterate stands
        return replace(unsolved, status=f"error: {exc}")
    status = str(sol.status).rsplit(".", 1)[-1]
    dual = np.asarray(sol.z, float)
    y = np.zeros(m)
    ne, nu = rows_e.size, rows_u.size
    np.add.at(y, rows_e, dual[:ne])
    np.add.at(y, rows_u, dual[ne: ne + nu])
    np.add.at(y, rows_l, -dual[ne + nu:])
    z = np.asarray(sol.x, float)
    solved = status == "Solved" and bool(np.all(np.isfinite(z))) and bool(np.all(np.isfinite(y)))
    return InteriorPointSolution(solved=solved, status=status, z=z, y=y, iterations=int(sol.iterations),
                                 objective=float(sol.obj_val))
