"""Quasi-definite KKT matrices ``[[diag(h), A^T], [A, -reg I]]`` and their factorisation.

Such a matrix (a positive diagonal block, a negative regularisation block) has an LDL^T factorisation
without pivoting: QDLDL's (the factorisation OSQP itself uses), whose triangular solves are several times
faster than SciPy's SuperLU on the planner's systems; a few steps of iterative refinement remove what
the missing pivoting costs in accuracy. Used by the Newton start (:mod:`planner_scp.scp.qp.kkt`) and the
guess path (:mod:`planner_scp.guesses.consistency`).
"""

from __future__ import annotations

import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def _accepts_upper() -> bool:
    """Whether this qdldl takes ``upper=True`` (a matrix given as its upper triangle, not triangled again)."""
    try:
        qdldl.Solver(sp.eye(1, format="csc"), upper=True)
    except TypeError:
        return False
    return True


#: keyword arguments of qdldl's Solver and update for a matrix given as its upper triangle
_UPPER = {"upper": True} if _accepts_upper() else {}


class _QdldlFactor:
    """QDLDL's factorisation with ``solve(vector)`` (SuperLU's interface); ``solver``: one of the same
    pattern to refactorise numerically (its ordering and symbolic factorisation are kept)."""

    def __init__(self, upper: sp.csc_matrix, solver: qdldl.Solver | None = None) -> None:
        self.refactorised = solver is not None  # numerically, with the ordering of ``solver``
        if solver is None:
            solver = qdldl.Solver(upper, **_UPPER)
        else:
            solver.update(upper, **_UPPER)
        self._solver = solver
        self.pattern = (upper.indptr, upper.indices)

    def same_pattern(self, upper: sp.csc_matrix) -> bool:
        indptr, indices = self.pattern
        return np.array_equal(indptr, upper.indptr) and np.array_equal(indices, upper.indices)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return self._solver.solve(np.ascontiguousarray(rhs, dtype=float))


def factorise(hessian_diag: np.ndarray, a_held: sp.csr_matrix, regularisation: float, like: object = None):
    """An LDL^T (QDLDL) or, where that fails, an LU (SuperLU) factorisation of the KKT matrix
    ``[[diag(h), A^T], [A, -reg I]]``; raises RuntimeError if it is singular. ``like``: an earlier
    factorisation whose ordering and symbolic factorisation are reused where it is QDLDL's and the pattern
    is the same (QDLDL's AMD ordering is most of a factorisation's time); it is refactorised in place."""
    upper = kkt_upper(hessian_diag, a_held, regularisation)
    try:
        if isinstance(like, _QdldlFactor) and like.same_pattern(upper):  # not a SuperLU fallback
            return _QdldlFactor(upper, like._solver)
        return _QdldlFactor(upper)
    except (ValueError, RuntimeError):
        return spla.splu(kkt_matrix(hessian_diag, a_held, regularisation))


def kkt_product(hessian_diag: np.ndarray, a_held: sp.csr_matrix, w: np.ndarray) -> np.ndarray:
    """The unregularised ``[[diag(h), A^T], [A, 0]] @ w`` without assembling the matrix (what iterative
    refinement towards the unregularised system needs)."""
    n = hessian_diag.size
    out = np.empty_like(w)
    out[:n] = hessian_diag * w[:n] + a_held.T @ w[n:]
    out[n:] = a_held @ w[:n]
    return out


def kkt_upper(hessian_diag: np.ndarray, a_held: sp.csr_matrix, regularisation: float) -> sp.csc_matrix:
    """The upper triangle of ``[[diag(h), A^T], [A, -reg I]]`` in CSC (what QDLDL factorises): column j < n
    holds ``h_j``, column n + i row i of ``A`` and ``-reg``; built from ``A``'s CSR arrays directly."""
    m, n = a_held.shape
    a = a_held.tocsr()
    a.sort_indices()
    row_nnz = np.diff(a.indptr)
    counts = np.concatenate([np.ones(n, dtype=np.int64), row_nnz + 1])
    indptr = np.zeros(n + m + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(indptr[-1], dtype=np.int64)
    data = np.empty(indptr[-1])
    indices[:n], data[:n] = np.arange(n), hessian_diag
    row = np.repeat(np.arange(m), row_nnz)
    pos = indptr[n:n + m][row] + np.arange(a.nnz) - a.indptr[row]
    indices[pos], data[pos] = a.indices, a.data
    tail = indptr[n + 1:] - 1
    indices[tail], data[tail] = n + np.arange(m), -regularisation
    return sp.csc_matrix((data, indices, indptr), shape=(n + m, n + m))


def kkt_matrix(hessian_diag: np.ndarray, a_held: sp.csr_matrix, regularisation: float) -> sp.csc_matrix:
    """``[[diag(h), A^T], [A, -reg I]]`` in CSC with sorted indices, assembled from ``A``'s CSR and CSC
    index arrays (what ``sp.bmat`` builds, without its general block bookkeeping, which was a large
    share of the equality start's time)."""
    m, n = a_held.shape
    a_csr = a_held.tocsr()
    a_csr.sort_indices()
    a_csc = a_csr.tocsc()
    a_csc.sort_indices()
    counts = np.concatenate([1 + np.diff(a_csc.indptr), np.diff(a_csr.indptr) + 1])
    indptr = np.zeros(n + m + 1, dtype=np.int32)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(indptr[-1], dtype=np.int32)
    data = np.empty(indptr[-1])
    head = indptr[:n]  # column j < n: the diagonal entry, then A's column j below it
    indices[head], data[head] = np.arange(n), hessian_diag
    col = np.repeat(np.arange(n), np.diff(a_csc.indptr))
    pos = head[col] + 1 + np.arange(a_csc.nnz) - a_csc.indptr[col]
    indices[pos], data[pos] = a_csc.indices + n, a_csc.data
    row = np.repeat(np.arange(m), np.diff(a_csr.indptr))  # column n + i: A's row i, then -reg
    pos = indptr[n:n + m][row] + np.arange(a_csr.nnz) - a_csr.indptr[row]
    indices[pos], data[pos] = a_csr.indices, a_csr.data
    tail = indptr[n + 1:] - 1
    indices[tail], data[tail] = n + np.arange(m), -regularisation
    return sp.csc_matrix((data, indices, indptr), shape=(n + m, n + m))
