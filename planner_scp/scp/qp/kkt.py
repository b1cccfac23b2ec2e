"""Bordered KKT systems: the Newton start's linear algebra, few sparse factorisations per plan (the
quasi-definite matrices and their LDL^T factorisation are :mod:`planner_scp.core.kkt`'s)."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.sparse as sp

from planner_scp.core.kkt import factorise, kkt_product

#: steps of iterative refinement towards the *unregularised* system: the regularisation keeps the
#: factorisation stable where held rows are dependent, but left alone its -reg * y shifts every held
#: row by up to reg |y|, and with the large multipliers of long horizons those shifts add up to a start
#: ADMM has to walk away from (refinement leaves the dependent directions where the first solve put them)
REFINEMENT_STEPS = 3
#: a held-row set that differs from the factorised one in more rows than this is factorised afresh
#: (each differing row costs one pair of triangular solves; a factorisation costs a few tens of them)
KKT_BORDER_MAX = 24
#: a row set is factorised as a kept set (:class:`KeptFactors`) it differs from in at most this many rows,
#: bordered by the difference (half the border: the steps that follow need room)
KEPT_REUSE_MAX = KKT_BORDER_MAX // 2
#: factorised row sets one plan keeps
KEPT_FACTORS = 8


class KeptFactors:
    """The row sets one plan's Newton starts have factorised, with their QDLDL factorisations.

    The next QP's systems have new values over the same constraint pattern, and a restart's working set
    is near the last QP's; a system over a kept row set is refactorised numerically only, reusing QDLDL's
    ordering and symbolic factorisation (most of a factorisation's time). Least recently used sets go
    beyond ``KEPT_FACTORS``.
    """

    def __init__(self, size: int = KEPT_FACTORS) -> None:
        self.size = size
        self.reused = 0  # factorisations that were numeric only, with a kept set's ordering
        self._kept: OrderedDict[bytes, tuple[np.ndarray, np.ndarray, object]] = OrderedDict()

    def nearest(self, rows: np.ndarray, n_rows: int) -> tuple[np.ndarray | None, int]:
        """The kept row set that differs least from ``rows`` (of ``n_rows``) and by how many rows."""
        mask = np.zeros(n_rows, dtype=bool)
        mask[rows] = True
        best, distance = None, n_rows + 1
        for kept_rows, kept_mask, _ in self._kept.values():
            if kept_mask.size == n_rows:
                d = int(np.count_nonzero(kept_mask != mask))
                if d < distance:
                    best, distance = kept_rows, d
        return best, distance

    def factor_of(self, rows: np.ndarray):
        """The kept factorisation of exactly ``rows`` (to refactorise in place), or None."""
        entry = self._kept.get(rows.tobytes())
        if entry is None:
            return None
        self._kept.move_to_end(rows.tobytes())
        return entry[2]

    def keep(self, rows: np.ndarray, n_rows: int, factor: object) -> None:
        if not hasattr(factor, "same_pattern"):  # a SuperLU fallback has nothing to reuse
            return
        key = rows.tobytes()
        if key in self._kept:  # refactorised in place: the same rows, a new factor object
            kept_rows, mask, _ = self._kept[key]
        else:
            kept_rows, mask = rows.copy(), np.zeros(n_rows, dtype=bool)
            mask[rows] = True
        self._kept[key] = (kept_rows, mask, factor)
        self._kept.move_to_end(key)
        while len(self._kept) > self.size:
            self._kept.popitem(last=False)


class HeldRowKKT:
    """KKT systems ``[[diag(h), A_S^T], [A_S, -reg I]]`` of the Newton start over changing sets ``S`` of
    held rows, from few sparse factorisations.

    The dual active-set steps solve such a system for row sets that differ from one to the next in a
    row or two. A set's matrix is factorised; a later set is that matrix bordered by the rows it adds
    and, for each row it drops, by a unit column that frees the row's equation and a unit row that pins
    its multiplier at zero (exactly the smaller system), solved through the dense Schur complement of
    the border, then refined towards the unregularised system (``REFINEMENT_STEPS``; the proximal
    weight makes these systems ill-conditioned). A set more than ``KKT_BORDER_MAX`` rows from the
    factorised one is factorised afresh, or as the nearest set ``kept`` (:class:`KeptFactors`) where
    that is within ``KEPT_REUSE_MAX`` rows.
    """

    def __init__(self, hessian: np.ndarray, a: sp.csr_matrix, regularisation: float,
                 kept: KeptFactors | None = None) -> None:
        self.hessian, self.a, self.reg = hessian, a, regularisation
        self.n = a.shape[1]
        self.base: np.ndarray | None = None
        self.kept = kept

    def _factorise(self, rows: np.ndarray) -> None:
        """Factorise the system over ``rows``, or over the nearest kept set (then bordered to ``rows``)."""
        m = self.a.shape[0]
        if self.kept is not None:
            near, distance = self.kept.nearest(rows, m)
            if near is not None and distance <= KEPT_REUSE_MAX:
                rows = near
        self.base = rows
        self.held = self.a[rows]
        like = self.kept.factor_of(rows) if self.kept is not None else None
        self.lu = factorise(self.hessian, self.held, self.reg, like=like)
        if self.kept is not None:
            self.kept.reused += int(getattr(self.lu, "refactorised", False))
            self.kept.keep(rows, m, self.lu)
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
              refinement: int = REFINEMENT_STEPS, row_multiple: tuple[int, float] | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Primal point and multipliers (one per entry of the sorted ``rows``) of the system holding
        ``rows`` at ``target``, primal right-hand side ``r_primal``. ``row_multiple`` ``(p, c)``: the
        right-hand side is ``c`` times row ``p`` of ``A`` with every target zero (a step direction), whose
        solve with the factorised matrix is row ``p``'s border column, cached for when ``p`` joins. Raises
        RuntimeError or LinAlgError if it is singular."""
        if self.base is not None:
            in_base = self.position[rows] >= 0
            dropped = self._dropped(rows)
        if self.base is None or np.count_nonzero(~in_base) + dropped.size > KKT_BORDER_MAX:
            self._factorise(rows)
            in_base = self.position[rows] >= 0
            dropped = self._dropped(rows)
        added = rows[~in_base]
        n, m0 = self.n, self.base.size
        r0 = np.zeros(n + m0)
        r0[:n] = r_primal
        r0[n + self.position[rows[in_base]]] = target[in_base]

        def unregularised(w: np.ndarray) -> np.ndarray:  # the base system without -reg I, times w
            return kkt_product(self.hessian, self.held, w)

        def base_solve(r: np.ndarray, first: bool) -> np.ndarray:
            if first and row_multiple is not None:
                return row_multiple[1] * self._solved_column("add", row_multiple[0])
            return self.lu.solve(r)

        if not (added.size or dropped.size):
            sol = base_solve(r0, True)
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

        def bordered(r_a: np.ndarray, r_b: np.ndarray, first: bool = False) -> tuple[np.ndarray, np.ndarray]:
            w0 = base_solve(r_a, first)
            v = np.linalg.solve(schur, r_b - border_t @ w0)
            for col, vj in zip(columns, v, strict=True):  # w0 - solved_border @ v without stacking the border
                w0 -= vj * col
            return w0, v

        w, v = bordered(r0, r_border, first=True)
        for _ in range(refinement):
            dw, dv = bordered(r0 - unregularised(w) - border @ v, r_border - border_t @ w)
            w, v = w + dw, v + dv
        y = np.empty(rows.size)
        y[in_base] = w[n + self.position[rows[in_base]]]
        y[~in_base] = v[:added.size]
        return w[:n], y

    def _dropped(self, rows: np.ndarray) -> np.ndarray:
        """The factorised set's rows that ``rows`` does not hold."""
        holds = np.zeros(self.position.size, dtype=bool)
        holds[rows] = True
        return self.base[~holds[self.base]]
