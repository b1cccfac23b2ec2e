"""Bordered KKT systems: the Newton start's linear algebra, few sparse factorisations per plan.

The systems are quasi-definite (a positive diagonal Hessian block, a negative regularisation block), so
they have an LDL^T factorisation without pivoting: QDLDL's (the factorisation OSQP itself uses), whose
triangular solves are several times faster than SciPy's SuperLU on them; the iterative refinement the
solves do anyway removes what the missing pivoting costs in accuracy.
"""

from __future__ import annotations

import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class _QdldlFactor:
    """QDLDL's factorisation with ``solve(vector)`` (SuperLU's interface)."""

    def __init__(self, matrix: sp.csc_matrix) -> None:
        self._solver = qdldl.Solver(sp.triu(matrix, format="csc"))

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return self._solver.solve(np.ascontiguousarray(rhs, dtype=float))


def factorise(matrix: sp.csc_matrix):
    """An LDL^T (QDLDL) or, where that fails, an LU (SuperLU) factorisation of a KKT matrix; raises
    RuntimeError if the matrix is singular."""
    try:
        return _QdldlFactor(matrix)
    except (ValueError, RuntimeError):
        return spla.splu(matrix)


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


#: steps of iterative refinement towards the *unregularised* system: the regularisation keeps the
#: factorisation stable where held rows are dependent, but left alone its -reg * y shifts every held
#: row by up to reg |y|, and with the large multipliers of long horizons those shifts add up to a start
#: ADMM has to walk away from (refinement leaves the dependent directions where the first solve put them)
REFINEMENT_STEPS = 3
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
    smaller system), solved through the dense Schur complement of the border, then refined towards the
    unregularised system (``REFINEMENT_STEPS``; the proximal weight makes these systems ill-conditioned). The
    factorisation dominates the start's time (docs/benchmarks.md), so it is done once per plan.
    """

    def __init__(self, hessian: np.ndarray, a: sp.csr_matrix, regularisation: float) -> None:
        self.hessian, self.a, self.reg = hessian, a, regularisation
        self.n = a.shape[1]
        self.base: np.ndarray | None = None

    def _factorise(self, rows: np.ndarray) -> None:
        self.base = rows
        self.matrix = kkt_matrix(self.hessian, self.a[rows], self.reg)
        self.lu = factorise(self.matrix)
        self.position = np.full(self.a.shape[0], -1)
        self.position[rows] = np.arange(rows.size)
        self._solved: dict[tuple[str, int], np.ndarray] = {}

    def _border(self, added: np.ndarray, dropped: np.ndarray) -> sp.csc_matrix:
        """The border columns: each added row of ``A`` in the primal block, a unit vector on each dropped
        row's multiplier."""
        a, n, size = self.a, self.n, self.n + self.base.size
        starts, stops = a.indptr[added], a.indptr[added + 1]
        lengths = np.concatenate([stops - starts, np.ones(dropped.size, dtype=starts.dtype)])
        indptr = np.concatenate([[0], np.cumsum(lengths)])
        take = np.concatenate([np.arange(b, e) for b, e in zip(starts, stops, strict=True)] or [np.zeros(0, int)])
        indices = np.concatenate([a.indices[take], n + self.position[dropped]])
        data = np.concatenate([a.data[take], np.ones(dropped.size)])
        return sp.csc_matrix((data, indices, indptr), shape=(size, added.size + dropped.size))

    def _solved_column(self, kind: str, row: int) -> np.ndarray:
        """The factorised matrix's inverse times the border column of an added or dropped ``row``
        (cached: successive row sets share most of their border)."""
        col = self._solved.get((kind, row))
        if col is None:
            rhs = np.zeros(self.n + self.base.size)
            if kind == "add":
                span = slice(self.a.indptr[row], self.a.indptr[row + 1])
                rhs[self.a.indices[span]] = self.a.data[span]
            else:
                rhs[self.n + self.position[row]] = 1.0
            col = self.lu.solve(rhs)
            self._solved[(kind, row)] = col
        return col

    def solve(self, rows: np.ndarray, r_primal: np.ndarray, target: np.ndarray,
              refinement: int = REFINEMENT_STEPS) -> tuple[np.ndarray, np.ndarray]:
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
        dual_reg = np.zeros(n + m0)
        dual_reg[n:] = self.reg

        def unregularised(w: np.ndarray) -> np.ndarray:  # the base system without -reg I, times w
            return self.matrix @ w + dual_reg * w

        if not (added.size or dropped.size):
            sol = self.lu.solve(r0)
            for _ in range(refinement):
                sol = sol + self.lu.solve(r0 - unregularised(sol))
            return sol[:n], sol[n:]
        k = added.size + dropped.size
        border = self._border(added, dropped)
        columns = [self._solved_column("add", int(r)) for r in added] + [self._solved_column("drop", int(r))
                                                                          for r in dropped]
        corner = np.zeros(k)
        corner[:added.size] = -self.reg
        r_border = np.zeros(k)
        r_border[:added.size] = target[~in_base]
        border_t = border.T.tocsr()
        schur = np.diag(corner) - np.column_stack([border_t @ col for col in columns])

        def bordered(r_a: np.ndarray, r_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            w0 = self.lu.solve(r_a)
            v = np.linalg.solve(schur, r_b - border_t @ w0)
            for col, vj in zip(columns, v, strict=True):  # w0 - solved_border @ v without stacking the border
                w0 -= vj * col
            return w0, v

        w, v = bordered(r0, r_border)
        for _ in range(refinement):
            dw, dv = bordered(r0 - unregularised(w) - border @ v, r_border - border_t @ w)
            w, v = w + dw, v + dv
        y = np.empty(rows.size)
        y[in_base] = w[n + self.position[rows[in_base]]]
        y[~in_base] = v[:added.size]
        return w[:n], y
