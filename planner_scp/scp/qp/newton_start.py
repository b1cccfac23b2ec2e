"""The Newton start of a QP: its solution by dual active-set steps (Goldfarb-Idnani), for ADMM to confirm.

The QP with a small proximal term, ``min 1/2 z'(P + eps I)z + (q - eps z0)'z`` subject to
``l <= A z <= u``, is strictly convex, so the dual method converges in finitely many steps: start from the
minimiser over a working set that is dual feasible (every held inequality's multiplier has its sign),
then, while a row is violated, raise the multiplier of the most violated one, dropping the held rows
whose multipliers reach zero on the way, until the row is satisfied and joins the set. Every step keeps
dual feasibility and raises the dual objective; each is one KKT solve with the working set changed by one
row (:class:`~planner_scp.scp.qp.kkt.HeldRowKKT`, bordered, refactorised now and then).

Where it converges its point and multipliers are the QP's KKT point, and ADMM stops at its first
termination check. The working set starts from the equality rows, the slacks at zero and, at a restart,
the rows the previous QP's multipliers mark (the active set changes little between SCP iterations, so a
restart needs a few steps). Rows are added one at a time in the order the violations ask for (changing
many at once, as a primal-dual active-set iteration does, cycles where an obstacle's touching knot moves
with every pass): the goal polytope's vertex and the knots where the path touches a keep-out box come out
as the dual steps find them. Where it does not converge within ``NEWTON_STEPS``, or stops making progress
(``PROGRESS_STEPS``: a cold straight line through a box, whose first subproblem's solution saturates the
penalty over a long run of knots, one step per knot), the point it reached is still a candidate start. Multipliers follow OSQP (``y >= 0`` on a row
held at its upper bound, ``y <= 0`` at its lower one).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from planner_scp.scp.qp.assembly import QPValues
from planner_scp.scp.qp.kkt import REFINEMENT_STEPS, HeldRowKKT, KeptFactors
from planner_scp.scp.qp.layout import QPLayout
from planner_scp.scp.qp.residual import Tolerance, kkt_residual

#: proximal weight: keeps the variables the cost leaves free (states, slacks) at ``z0`` where the held
#: rows do too, and makes the QP strictly convex
PROXIMAL = 1e-6
#: dual regularisation of the KKT systems (refined away: :data:`~planner_scp.scp.qp.kkt.REFINEMENT_STEPS`)
REGULARISATION = 1e-9
#: most dual active-set steps of one start
NEWTON_STEPS = 200
#: a start is given up when the least violation of a window of PROGRESS_STEPS measured violations (the
#: steps that pick a new row) is above PROGRESS_SHARE of the least of the window before (the first
#: window: of the first violation). Where it converges the violation falls window by window, though
#: not step by step: fixing one knot of a run along a box uncovers the next (a single-step test gave
#: up on such starts); a cold line through boxes whose run of knots the penalty saturates falls so
#: slowly that ADMM from the point reached is the cheaper way on
PROGRESS_STEPS = 20
PROGRESS_SHARE = 0.7
#: previous multipliers smaller than this (relative to the largest) do not mark a row as active
HINT_TOL = 1e-3

#: rows violated by less than this share of OSQP's primal tolerance count as satisfied
VIOLATION_SHARE = 0.1
#: a constraint whose step direction changes it by less than this is dependent on the working set
DEPENDENT = 1e-12
#: step directions are solved unrefined; one that changes its row by less than this is refined once
#: before the test above (unrefined, the regularisation leaves ~1e-9 on a dependent row; an
#: independent one changes by far more, its multiplier acting through the cost's curvature)
UNREFINED_DEPENDENT = 1e-6
#: the point and multipliers are re-solved from the working set after this many added rows (between, the
#: steps update them; a re-solve clears the rounding the updates accumulate)
RESOLVE_EVERY = 8
#: a multiplier beyond this means a (near-)singular working set
MAX_DUAL = 1e8


class DualActiveSet:
    """Working set, point and multipliers of one dual active-set solve (see the module docstring).

    ``side[i]`` is +1 for a row held at its upper bound, -1 at its lower one, 0 for a free row;
    equality rows are always held (side 2) and their multipliers have no sign.
    """

    def __init__(self, a: sp.csr_matrix, hessian: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 z0: np.ndarray, proximal: float, regularisation: float, kept: KeptFactors | None = None) -> None:
        self.a, self.lo, self.hi = a, lo, hi
        self.r_primal = proximal * z0 - q
        self.system = HeldRowKKT(hessian, a, regularisation, kept)
        equality = (hi - lo) <= 1e-12 * (1.0 + np.abs(lo))
        self.side = np.where(equality, 2, 0).astype(np.int8)
        self.z = np.array(z0, dtype=float)
        self.y = np.zeros(a.shape[0])
        self.pending: tuple[int, int] | None = None  # a row whose multiplier is being raised: (row, side)
        self.adds = 0
        self.violation = 0.0  # the largest violation most_violated saw

    def held(self) -> np.ndarray:
        return np.flatnonzero(self.side != 0)

    def targets(self, rows: np.ndarray) -> np.ndarray:
        s = self.side[rows]
        return np.where(s == 1, self.hi[rows], self.lo[rows])

    def _solve(self, r_primal: np.ndarray, targets: np.ndarray, refinement: int = REFINEMENT_STEPS,
               row_multiple: tuple[int, float] | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        rows = self.held()
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore", spla.MatrixRankWarning)
                z, y_held = self.system.solve(rows, r_primal, targets, refinement, row_multiple)
        except (RuntimeError, np.linalg.LinAlgError):
            return None
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(y_held))) or np.max(np.abs(y_held), initial=0) > MAX_DUAL:
            return None
        y = np.zeros(self.y.size)
        y[rows] = y_held
        return z, y

    def resolve(self) -> bool:
        """The minimiser over the working set (with the pending row's multiplier); False if singular."""
        r = self.r_primal.copy()
        if self.pending is not None:
            p = self.pending[0]
            r -= self.a[p].toarray().ravel() * self.y[p]
        rows = self.held()
        out = self._solve(r, self.targets(rows))
        if out is None:
            return False
        y_pending = self.y[self.pending[0]] if self.pending is not None else 0.0
        self.z, self.y = out
        if self.pending is not None:
            self.y[self.pending[0]] = y_pending
        return True

    def wrong_signs(self) -> np.ndarray:
        """Held inequality rows whose multiplier has the wrong sign."""
        tol = 1e-9 * max(1.0, float(np.max(np.abs(self.y))))
        return np.flatnonzero(((self.side == 1) & (self.y < -tol)) | ((self.side == -1) & (self.y > tol)))

    def most_violated(self, tol: Tolerance) -> tuple[int, int] | None:
        """The free row violated most (by more than ``VIOLATION_SHARE`` of OSQP's primal tolerance) and the
        bound it violates (+1 upper, -1 lower), or None. Keeps the violation in ``self.violation``."""
        az = self.a @ self.z
        margin = VIOLATION_SHARE * (tol.eps_abs + tol.eps_rel * np.abs(az))
        free = self.side == 0
        over = np.where(free, az - self.hi - margin, 0.0)
        under = np.where(free, self.lo - margin - az, 0.0)
        io, iu = int(np.argmax(over)), int(np.argmax(under))
        self.violation = max(float(over[io]), float(under[iu]), 0.0)
        if self.violation <= 0.0:
            return None
        return (io, 1) if over[io] >= under[iu] else (iu, -1)

    def step(self, p: int, sign: int) -> bool:
        """Raise row ``p``'s multiplier until it is satisfied or a held row's multiplier reaches zero
        (then that row is dropped and ``p`` stays pending). False if no step is possible."""
        a_p = self.a[p].toarray().ravel()
        rows = self.held()
        # a direction, unrefined (the point is re-solved); its base solve is row p's border column
        out = self._solve(-sign * a_p, np.zeros(rows.size), refinement=0, row_multiple=(p, -float(sign)))
        if out is None:
            return False
        dz, dy = out
        change = float(a_p @ dz)
        if abs(change) <= UNREFINED_DEPENDENT:
            # perhaps a row dependent on the working set, which the regularisation hides: refine to tell
            out = self._solve(-sign * a_p, np.zeros(rows.size), refinement=1, row_multiple=(p, -float(sign)))
            if out is None:
                return False
            dz, dy = out
            change = float(a_p @ dz)
        bound = self.hi[p] if sign == 1 else self.lo[p]
        gap = bound - float(a_p @ self.z)
        t_full = gap / change if abs(change) > DEPENDENT and gap * change > 0 else np.inf
        held_sides = self.side[rows]
        mu, dmu = held_sides * self.y[rows], held_sides * dy[rows]
        blocking = (np.abs(held_sides) == 1) & (dmu < 0)
        t_drop, k = np.inf, -1
        if blocking.any():
            ratios = np.where(blocking, np.maximum(mu, 0.0) / np.where(blocking, -dmu, 1.0), np.inf)
            k = int(np.argmin(ratios))
            t_drop = float(ratios[k])
        t = min(t_full, t_drop)
        if not np.isfinite(t):
            return False
        self.z = self.z + t * dz
        self.y = self.y + t * dy
        self.y[p] += sign * t
        if t_full <= t_drop:
            self.side[p] = sign
            self.pending = None
            self.adds += 1
            return self.resolve() if self.adds % RESOLVE_EVERY == 0 else True
        dropped = rows[k]
        self.side[dropped] = 0
        self.y[dropped] = 0.0
        self.pending = (p, sign)
        return True


@dataclass(frozen=True)
class NewtonStart:
    """A primal-dual start and how it was found."""

    z: np.ndarray
    y: np.ndarray
    residual: float  # kkt_residual of (z, y): <= 1 means OSQP accepts it as the solution
    steps: int  # dual active-set steps it took
    converged: bool  # no violated row left: the QP's solution (with the proximal term)


def newton_start(layout: QPLayout, values: QPValues, z0: np.ndarray, tol: Tolerance,
                 hint: np.ndarray | None = None, max_steps: int = NEWTON_STEPS,
                 kept: KeptFactors | None = None, a: sp.csr_matrix | None = None) -> NewtonStart | None:
    """The QP's solution by dual active-set steps from ``z0`` (scaled) and the working set the multipliers
    ``hint`` mark (see the module docstring); None if ``z0`` is not finite or the first working set is
    singular. ``kept``: the plan's factorised row sets, reused by this start and kept for the next; ``a``:
    the constraint matrix in CSR, where the caller has it."""
    if not np.all(np.isfinite(z0)):
        return None
    a = sp.csr_matrix(layout.matrix(values.vals)) if a is None else a
    lo, hi = values.l, values.u
    das = DualActiveSet(a, values.P.diagonal() + PROXIMAL, values.q, lo, hi, z0, PROXIMAL, REGULARISATION, kept)
    slack = layout.slack_rows
    das.side[slack] = -1  # slacks at zero
    if hint is not None and np.any(hint):
        marked = (das.side == 0) & (np.abs(hint) > HINT_TOL * float(np.max(np.abs(hint))))
        das.side[marked & (hint > 0)] = 1
        das.side[marked & (hint < 0)] = -1
        ball = layout.row_blocks["goal_ball"]
        held_ball = np.flatnonzero(das.side[ball] == 1)
        at_vertex = 2 if layout.planar else 3
        if held_ball.size > at_vertex:
            drop = held_ball[np.argsort(-np.abs(hint[ball][held_ball]))[at_vertex:]]
            das.side[ball.start + drop] = 0
    if hint is not None:  # slacks the previous solution used are free
        positive = z0[layout.off_tr:] > tol.eps_abs
        das.side[slack.start + np.flatnonzero(positive)] = 0
    for _ in range(20):  # dual feasibility of the first working set
        if not das.resolve():
            return None
        wrong = das.wrong_signs()
        if not wrong.size:
            break
        das.side[wrong] = 0
    steps, converged, measured = 0, False, 0
    window_least, last_least = np.inf, None  # least violation of this window, and of the last one
    while steps < max_steps:
        nxt = das.pending
        if nxt is None:  # a step that raises a pending row's multiplier measures no violation
            nxt = das.most_violated(tol)
            if nxt is None:
                converged = True
                break
            last_least = das.violation if last_least is None else last_least
            window_least = min(window_least, das.violation)
            measured += 1
            if measured % PROGRESS_STEPS == 0:
                if window_least > PROGRESS_SHARE * last_least:
                    break  # not on its way: a saturated run of knots, one step per knot (module docstring)
                last_least, window_least = window_least, np.inf
        steps += 1
        if not das.step(*nxt):
            break
    if das.pending is None and not das.resolve():
        return None
    y = das.y
    residual = kkt_residual(a, values.P, values.q, lo, hi, das.z, y, tol)
    return NewtonStart(z=das.z, y=y, residual=residual, steps=steps, converged=converged and das.pending is None)
