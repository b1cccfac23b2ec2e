"""Bordered KKT systems: the equality start's linear algebra, one sparse factorisation per plan."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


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


#: a held-row set that differs from the factorised one in more rows than this is factorised afresh
#: (each differing row costs one pair of triangular solves; a factorisation costs a few tens of them)
KKT_BORDER_MAX = 24


class HeldRowKKT:
    """KKT systems ``[[diag(h), A_S^T], [A_S, -reg I]]`` of the equality start over changing sets
    ``S`` of held rows, from one sparse factorisation.

    The equality start solves such a system for up to six row sets that differ in a few rows (the
    terminal pose released, wrong-sign rows dropped). The first set's matrix is factorised; a later
    set is that matrix bordered by the rows it adds and, for each row it drops, by a unit column
    that frees the row's equation and a unit row that pins its multiplier at zero (exactly the
    smaller system), solved through the dense Schur complement of the border and one step of
    iterative refinement (the proximal weight 1e-6 makes these systems ill-conditioned). The
    factorisation dominates the start's time (docs/benchmarks.md), so it is done once per plan.
    """

    def __init__(self, hessian: np.ndarray, a: sp.csr_matrix, regularisation: float) -> None:
        self.hessian, self.a, self.reg = hessian, a, regularisation
        self.n = a.shape[1]
        self.base: np.ndarray | None = None

    def _factorise(self, rows: np.ndarray) -> None:
        self.base = rows
        self.matrix = kkt_matrix(self.hessian, self.a[rows], self.reg)
        self.lu = spla.splu(self.matrix)
        self.position = np.full(self.a.shape[0], -1)
        self.position[rows] = np.arange(rows.size)

    def solve(self, rows: np.ndarray, r_primal: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Primal point and multipliers (one per entry of the sorted ``rows``) of the system holding
        ``rows`` at ``target``, primal right-hand side ``r_primal``. Raises RuntimeError or
        LinAlgError if it is singular."""
        if self.base is not None:
            in_base = self.position[rows] >= 0
            added = rows[~in_base]
            dropped = np.setdiff1d(self.base, rows, assume_unique=True)
        if self.base is None or added.size + dropped.size > KKT_BORDER_MAX:
            self._factorise(rows)
            added = dropped = rows[:0]
            in_base = np.ones(rows.size, dtype=bool)
        n, m0 = self.n, self.base.size
        r0 = np.zeros(n + m0)
        r0[:n] = r_primal
        r0[n + self.position[rows[in_base]]] = target[in_base]
        if not (added.size or dropped.size):
            sol = self.lu.solve(r0)
            return sol[:n], sol[n:]
        k = added.size + dropped.size
        border = np.zeros((n + m0, k))
        border[:n, :added.size] = self.a[added].toarray().T
        border[n + self.position[dropped], added.size + np.arange(dropped.size)] = 1.0
        corner = np.zeros(k)
        corner[:added.size] = -self.reg
        r_border = np.zeros(k)
        r_border[:added.size] = target[~in_base]
        solved_border = self.lu.solve(border)
        schur = np.diag(corner) - border.T @ solved_border

        def bordered(r_a: np.ndarray, r_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            w0 = self.lu.solve(r_a)
            v = np.linalg.solve(schur, r_b - border.T @ w0)
            return w0 - solved_border @ v, v

        w, v = bordered(r0, r_border)
        dw, dv = bordered(r0 - self.matrix @ w - border @ v, r_border - border.T @ w - corner * v)
        w, v = w + dw, v + dv
        y = np.empty(rows.size)
        y[in_base] = w[n + self.position[rows[in_base]]]
        y[~in_base] = v[:added.size]
        return w[:n], y
