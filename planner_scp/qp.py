"""GuSTO's convex subproblem (paper eq. 2) as one OSQP problem whose sparsity never changes.

Decision vector ``z = [x_0..x_N, u_0..u_{N-1}, s_tr_1..s_tr_N, s_obs_(k,j)]`` in *scaled*
coordinates (see :class:`Scaling`): positions relative to the start and divided by a length
scale, velocities by ``v_max``, rates by ``w_max``, forces by ``F_max``, moments by ``M_max``.

Constraint blocks (rows of ``A``; ``l <= A z <= u``):

* bounds   identity on x and u: initial state, keep-in box shrunk by the robot radius + 1 cm, terminal
           position box, zero terminal velocity and rate, planar fixes, per-axis limits;
* dynamics ``x_{k+1} = psi_k + Ad_k (x_k - xr_k) + Bd_k (u_k - ur_k)`` (hard);
* terminal ``||r_N - r_goal|| <= delta`` as a 26-face polytope inscribed in the ball
           (``BALL_DIRECTIONS``, 85 % of its radius) and the vector part of ``q_goal^* (x) q_N``
           (linear in q_N) in the cube inscribed in ``||vec|| <= sin(tol/2)``, which bounds
           ``angle(q_N, q_goal) <= tol`` (no 4-component quaternion equality, which linearisation
           can make infeasible);
* norms    ``||v||, ||w||, ||F||, ||M||``: the per-axis box plus the tangent plane of the norm ball
           at the reference, an outer polytope that is exact at convergence;
* trust    ``|x_k - xr_k|_inf <= Delta + s_tr_k`` (penalised trust region, paper's olive term);
* keep-out ``sd(r_ref) + n . (r - r_ref) + KEEPOUT_SCALE s_obs >= d_safe`` (penalised, paper's
           purple term, slack in units of KEEPOUT_SCALE = 0.1 m);
* slacks   ``s >= 0``.

Cost ``sum_k u_k^T R u_k dt / (F_max^2 T) + omega (sum s_tr + sum s_obs)``. The pattern is
built once per plan; each SCP iteration rewrites values in place (``update(Ax=, q=, l=, u=)``).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from enum import IntEnum
from types import MappingProxyType

import numpy as np
import osqp
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import linprog, nnls  # at import: the first plan should not pay for loading them

from planner_scp.core.dynamics import NU, NX, Q, R, V, W
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import conjugate, left_matrix

INF = 1e30
#: distance kept from the keep-in walls beyond the robot radius (relaxed where the start or goal is
#: closer): a plan that touches the wall exactly fails a validator that resamples it (choreographer)
KEEPIN_MARGIN = 0.01
#: unit of the keep-out slack: the penalty is omega per KEEPOUT_SCALE metres of violation per knot,
#: so that omega_0 already makes the exact penalty exact for clearances of centimetres
KEEPOUT_SCALE = 0.1
#: a row counts as active for the dual estimate within this (relative) distance of its bound
DUAL_ACTIVE_TOL = 1e-4
#: Tikhonov term of the dual least squares: A_act has dependent rows (a bound and a dynamics row
#: fixing the same x_0 component), and the minimum-norm split between them is what OSQP needs
DUAL_REGULARISATION = 1e-8
#: proximal weight of the equality-constrained start (:meth:`ConvexSubproblem.equality_start`): keeps
#: the variables the cost leaves free (states, slacks) at the guess where the constraints do too
EQUALITY_START_PROXIMAL = 1e-6
#: dual regularisation of its KKT system (the equality rows include dependent pairs, as above)
EQUALITY_START_REGULARISATION = 1e-9
#: a held row's multiplier of the wrong sign smaller than this (relative to the largest) is rounding, not a
#: row that would leave its bound: the regularisation above leaves ~1e-7 on dependent rows
EQUALITY_START_SIGN_TOL = 1e-6
#: a multiplier of the equality-constrained start beyond this means a (near-)singular KKT system
EQUALITY_START_MAX_DUAL = 1e6

#: unit directions of the fixed part of the norm polytope (the cube); with the tangent row at the
#: reference this is exact at convergence, and measured faster than adding the cube diagonals
NORM_DIRECTIONS = np.eye(3)

def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])


def _inscribed_factor(directions: np.ndarray, samples: int = 20000) -> float:
    """cos of the covering angle: scaling the bounds by it puts the polytope inside the unit ball."""
    rng = np.random.default_rng(0)
    v = rng.normal(size=(samples, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    cover = np.arccos(np.clip(np.max(v @ directions.T, axis=1), -1, 1)).max()
    return float(np.cos(cover * 1.05))


#: directions of the terminal position polytope: more directions fit the ball better but were
#: measured to cost OSQP iterations; 26 keep 85 % of the radius (the inscribed cube: 58 %)
BALL_DIRECTIONS = _fibonacci_sphere(26)
BALL_INSCRIBED = _inscribed_factor(BALL_DIRECTIONS)

def _polytope_vertices(directions: np.ndarray, free_axes: tuple[int, ...] = (0, 1, 2)) -> np.ndarray:
    """Vertices of ``{p : directions @ p <= 1}`` with the axes not in ``free_axes`` fixed at zero,
    as points in 3-D: every subset of ``len(free_axes)`` rows that meets in one point inside."""
    from itertools import combinations

    d = directions[:, list(free_axes)]
    combos = np.array(list(combinations(range(d.shape[0]), d.shape[1])))
    systems = d[combos]
    regular = np.abs(np.linalg.det(systems)) > 1e-9
    points = np.linalg.solve(systems[regular], np.ones((int(regular.sum()), d.shape[1], 1)))[..., 0]
    points = points[np.all(points @ d.T <= 1.0 + 1e-9, axis=1)]
    points = np.unique(np.round(points, 12), axis=0)
    out = np.zeros((points.shape[0], 3))
    out[:, list(free_axes)] = points
    return out


#: vertices of the unit goal polytope ``{p : BALL_DIRECTIONS p <= 1}``, and of its cross-section at
#: zero height (a planar robot, whose terminal height is fixed at the goal's)
BALL_VERTICES = _polytope_vertices(BALL_DIRECTIONS)
BALL_VERTICES_PLANAR = _polytope_vertices(BALL_DIRECTIONS, (0, 1))

# structural non-zeros of the discrete Jacobians (see dynamics.discretize)
_AD_BLOCKS = [(R, R, "diag"), (R, V, "diag"), (V, V, "diag"), (Q, Q, "full"), (Q, W, "full"), (W, W, "full")]
_BD_BLOCKS = [(R, slice(0, 3), "diag"), (V, slice(0, 3), "diag"), (Q, slice(3, 6), "full"), (W, slice(3, 6), "full")]


def _pattern(blocks: list) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = [], []
    for rs, cs, kind in blocks:
        r = np.arange(rs.start, rs.stop)
        c = np.arange(cs.start, cs.stop)
        if kind == "diag":
            rows.append(r)
            cols.append(c)
        else:
            rr, cc = np.meshgrid(r, c, indexing="ij")
            rows.append(rr.ravel())
            cols.append(cc.ravel())
    return np.concatenate(rows), np.concatenate(cols)


AD_PATTERN = _pattern(_AD_BLOCKS)
BD_PATTERN = _pattern(_BD_BLOCKS)


#: sparsity patterns by (N, obstacle count), shared read-only between plans (ConvexSubproblem._build_pattern)
_PATTERNS: dict[tuple[int, int], dict] = {}
_PATTERN_CACHE_SIZE = 16
_PATTERN_FIELDS = ("blocks", "row_blocks", "n_rows", "coo_rows", "coo_cols", "perm", "csc_indices", "csc_indptr")


class QPStatus(IntEnum):
    """Outcome of one subproblem solve, mapped from OSQP's status."""

    SOLVED = 1
    SOLVED_INACCURATE = 2
    MAX_ITERATIONS = 3
    INFEASIBLE = 4
    ERROR = 5


def _kkt_matrix(hessian_diag: np.ndarray, a_held: sp.csr_matrix, regularisation: float) -> sp.csc_matrix:
    """``[[diag(h), A^T], [A, -reg I]]`` in CSC with sorted indices, assembled from ``A``'s CSR and CSC
    index arrays (what ``sp.bmat`` builds, without its general block bookkeeping: a third of the
    equality start's time at N = 100)."""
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
#: (each differing row costs one pair of triangular solves; a factorisation costs about 20 at N = 100)
KKT_BORDER_MAX = 24


class _HeldRowKKT:
    """KKT systems ``[[diag(h), A_S^T], [A_S, -reg I]]`` of the equality start over changing sets
    ``S`` of held rows, from one sparse factorisation.

    The equality start solves such a system for up to six row sets that differ in a few rows (the
    terminal pose released, wrong-sign rows dropped). The first set's matrix is factorised; a later
    set is that matrix bordered by the rows it adds and, for each row it drops, by a unit column
    that frees the row's equation and a unit row that pins its multiplier at zero (exactly the
    smaller system), solved through the dense Schur complement of the border and one step of
    iterative refinement (the proximal weight 1e-6 makes these systems ill-conditioned). Measured:
    the factorisation was two thirds of the start's time at N = 100 (``bench/README.md``).
    """

    def __init__(self, hessian: np.ndarray, a: sp.csr_matrix, regularisation: float) -> None:
        self.hessian, self.a, self.reg = hessian, a, regularisation
        self.n = a.shape[1]
        self.base: np.ndarray | None = None

    def _factorise(self, rows: np.ndarray) -> None:
        self.base = rows
        self.matrix = _kkt_matrix(self.hessian, self.a[rows], self.reg)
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


def _map_status(status_val: int) -> QPStatus:
    s = osqp.SolverStatus
    if status_val == s.OSQP_SOLVED:
        return QPStatus.SOLVED
    if status_val == s.OSQP_SOLVED_INACCURATE:
        return QPStatus.SOLVED_INACCURATE
    if status_val in (s.OSQP_MAX_ITER_REACHED, s.OSQP_TIME_LIMIT_REACHED):
        return QPStatus.MAX_ITERATIONS
    if status_val in (s.OSQP_PRIMAL_INFEASIBLE, s.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
                      s.OSQP_DUAL_INFEASIBLE, s.OSQP_DUAL_INFEASIBLE_INACCURATE):
        return QPStatus.INFEASIBLE
    return QPStatus.ERROR


@dataclass(frozen=True)
class Scaling:
    """Affine map between physical and scaled variables: ``x = offset + scale * x_scaled``."""

    x_offset: np.ndarray
    x_scale: np.ndarray
    u_scale: np.ndarray
    length: float

    @staticmethod
    def for_problem(problem: PlanProblem, enabled: bool = True) -> Scaling:
        if not enabled:
            return Scaling(np.zeros(NX), np.ones(NX), np.ones(NU), 1.0)
        lim = problem.limits
        length = max(float(np.linalg.norm(problem.goal.position - problem.start.position)), 0.25)
        x_offset = np.zeros(NX)
        x_offset[R] = problem.start.position
        x_scale = np.concatenate([np.full(3, length), np.full(3, lim.v_max), np.ones(4), np.full(3, lim.w_max)])
        u_scale = np.concatenate([np.full(3, lim.f_max), np.full(3, lim.m_max)])
        return Scaling(x_offset, x_scale, u_scale, length)

    def scale_x(self, x: np.ndarray) -> np.ndarray:
        return (x - self.x_offset) / self.x_scale

    def unscale_x(self, xs: np.ndarray) -> np.ndarray:
        return self.x_offset + self.x_scale * xs


@dataclass(frozen=True)
class Linearization:
    """Everything the subproblem needs about the reference ``(x_ref, u_ref)``."""

    x_ref: np.ndarray  # (N+1, 13)
    u_ref: np.ndarray  # (N, 6)
    psi: np.ndarray  # (N, 13) discrete map at the reference
    Ad: np.ndarray  # (N, 13, 13)
    Bd: np.ndarray  # (N, 13, 6)
    sd: np.ndarray  # (N, n_obs) signed distance of r_ref_k, k = 1..N
    sd_grad: np.ndarray  # (N, n_obs, 3)


@dataclass
class QPSolution:
    status: QPStatus
    x: np.ndarray  # physical (N+1, 13)
    u: np.ndarray  # physical (N, 6)
    trust_slack: np.ndarray  # (N,), scaled units
    obstacle_slack: np.ndarray  # (N, n_obs), units of KEEPOUT_SCALE metres
    iterations: int
    osqp_time_s: float
    objective: float


class ConvexSubproblem:
    """The QP of one plan: pattern and OSQP workspace built once, values updated per iteration."""

    def __init__(self, problem: PlanProblem, lin: Linearization, trust_region: float, penalty: float,
                 osqp_settings: dict, scale_variables: bool = True):
        self.problem = problem
        self.scaling = Scaling.for_problem(problem, scale_variables)
        N, n_obs = problem.num_knots, len(problem.obstacles)
        self.N, self.n_obs = N, n_obs
        # variable offsets
        self.nX = NX * (N + 1)
        self.off_u = self.nX
        self.off_tr = self.off_u + NU * N
        self.off_ob = self.off_tr + N
        self.nz = self.off_ob + N * n_obs
        self._build_pattern()
        self._fill_constant()
        self._fill(lin, trust_region, penalty)
        matrix = self._matrix()
        #: wall time spent inside OSQP calls (setup, update, warm_start, solve) not yet reported
        self.osqp_time_s = 0.0
        self._last_z: np.ndarray | None = None  # scaled solution of the last solve
        t0 = time.perf_counter()
        self.solver = osqp.OSQP()
        self.solver.setup(self.P, self.q, matrix, self.l, self.u, **osqp_settings)
        self.osqp_time_s += time.perf_counter() - t0

    # ------------------------------------------------------------------ pattern
    def xi(self, k, i) -> np.ndarray:
        return NX * np.asarray(k)[..., None] + np.asarray(i)

    def ui(self, k, j) -> np.ndarray:
        return self.off_u + NU * np.asarray(k)[..., None] + np.asarray(j)

    def _build_pattern(self) -> None:
        """The sparsity pattern, shared read-only by every plan with the same N and obstacle count
        (it depends on nothing else); values and bounds are each plan's own."""
        key = (self.N, self.n_obs)
        shared = _PATTERNS.get(key)
        if shared is None:
            self._compute_pattern()
            shared = {name: getattr(self, name) for name in _PATTERN_FIELDS}
            shared["blocks"], shared["row_blocks"] = MappingProxyType(self.blocks), MappingProxyType(self.row_blocks)
            for name in ("coo_rows", "coo_cols", "perm", "csc_indices", "csc_indptr"):
                shared[name].setflags(write=False)
            while len(_PATTERNS) >= _PATTERN_CACHE_SIZE:
                _PATTERNS.pop(next(iter(_PATTERNS)))
            _PATTERNS[key] = shared
        self.__dict__.update(shared)
        self.vals = np.zeros(self.coo_rows.size)
        self.l = np.full(self.n_rows, -INF)
        self.u = np.full(self.n_rows, INF)

    def _compute_pattern(self) -> None:
        N, n_obs = self.N, self.n_obs
        rows, cols = [], []
        self.blocks: dict[str, slice] = {}  # COO entry ranges
        self.row_blocks: dict[str, slice] = {}
        nrow = 0
        nnz = 0

        def add(name: str, r: np.ndarray, c: np.ndarray, n_rows: int) -> None:
            nonlocal nrow, nnz
            rows.append(r.ravel() + nrow)
            cols.append(c.ravel())
            self.blocks[name] = slice(nnz, nnz + r.size)
            self.row_blocks[name] = slice(nrow, nrow + n_rows)
            nnz += r.size
            nrow += n_rows

        # bounds: identity on x and u
        n_xu = self.nX + NU * N
        add("bounds", np.arange(n_xu), np.arange(n_xu), n_xu)
        # dynamics: rows 13k..13k+12 for k = 0..N-1
        k = np.arange(N)
        r_next = (NX * k[:, None] + np.arange(NX)).ravel()
        c_next = self.xi(k + 1, np.arange(NX)).ravel()
        ar, ac = AD_PATTERN
        r_a = (NX * k[:, None] + ar).ravel()
        c_a = self.xi(k, ac).ravel()
        br, bc = BD_PATTERN
        r_b = (NX * k[:, None] + br).ravel()
        c_b = self.ui(k, bc).ravel()
        dyn_start = nnz
        add("dyn_next", r_next, c_next, 0)
        add("dyn_A", r_a, c_a, 0)
        add("dyn_B", r_b, c_b, NX * N)
        self.row_blocks["dyn"] = slice(self.row_blocks["dyn_B"].start, self.row_blocks["dyn_B"].stop)
        del dyn_start
        # terminal attitude: 3 rows x 4 quaternion components of x_N
        nb = BALL_DIRECTIONS.shape[0]
        add("att", np.repeat(np.arange(3), 4), np.tile(self.xi(N, np.arange(6, 10)).ravel(), 3), 3)
        add("goal_ball", np.repeat(np.arange(nb), 3), np.tile(self.xi(N, np.arange(3)).ravel(), nb), nb)
        # norm polytopes: (7 fixed + 1 tangent) rows per vector per knot
        nd = NORM_DIRECTIONS.shape[0] + 1
        for name, first_cols in (("norm_v", self.xi(np.arange(1, N + 1), np.arange(3, 6))),
                                 ("norm_w", self.xi(np.arange(1, N + 1), np.arange(10, 13))),
                                 ("norm_f", self.ui(np.arange(N), np.arange(0, 3))),
                                 ("norm_m", self.ui(np.arange(N), np.arange(3, 6)))):
            n_vec = first_cols.shape[0]
            r = np.repeat(np.arange(n_vec * nd), 3)
            c = np.repeat(first_cols, nd, axis=0).ravel()
            add(name, r, c, n_vec * nd)
        # trust region: for k = 1..N, each of 13 components: x - s <= xr + D and x + s >= xr - D
        kk = np.arange(1, N + 1)
        xcols = self.xi(kk, np.arange(NX)).ravel()
        scols = np.repeat(self.off_tr + kk - 1, NX)
        n_tr = NX * N
        r = np.concatenate([np.arange(n_tr), np.arange(n_tr), n_tr + np.arange(n_tr), n_tr + np.arange(n_tr)])
        c = np.concatenate([xcols, scols, xcols, scols])
        add("trust", r, c, 2 * n_tr)
        # keep-out: row (k, j): n . r_k + s_kj
        if n_obs:
            kj_k = np.repeat(kk, n_obs)
            kj_j = np.tile(np.arange(n_obs), N)
            rcols = self.xi(kj_k, np.arange(3))
            r = np.repeat(np.arange(N * n_obs), 4)
            c = np.column_stack([rcols, self.off_ob + (kj_k - 1) * n_obs + kj_j]).ravel()
            add("obs", r, c, N * n_obs)
        # slacks >= 0
        n_s = self.nz - self.off_tr
        add("slack", np.arange(n_s), self.off_tr + np.arange(n_s), n_s)
        self.n_rows = nrow
        self.coo_rows = np.concatenate(rows)
        self.coo_cols = np.concatenate(cols)
        self.vals = np.zeros(self.coo_rows.size)
        # permutation COO -> CSC data order (no duplicate entries by construction)
        marker = sp.csc_matrix((np.arange(1, self.vals.size + 1, dtype=float), (self.coo_rows, self.coo_cols)),
                               shape=(self.n_rows, self.nz))
        marker.sort_indices()
        if marker.nnz != self.vals.size:
            raise AssertionError("duplicate entries in the QP pattern")
        self.perm = marker.data.astype(np.int64) - 1
        self.csc_indices, self.csc_indptr = marker.indices.copy(), marker.indptr.copy()

    def _matrix(self) -> sp.csc_matrix:
        return sp.csc_matrix((self.vals[self.perm], self.csc_indices, self.csc_indptr), shape=(self.n_rows, self.nz))

    # ------------------------------------------------------------------ constant values
    def _fill_constant(self) -> None:
        pb, sc, N = self.problem, self.scaling, self.N
        lim, env = pb.limits, pb.environment
        self.vals[self.blocks["bounds"]] = 1.0
        self.vals[self.blocks["dyn_next"]] = 1.0
        self.vals[self.blocks["slack"]] = 1.0
        # trust region coefficients: +1 on x, -1/+1 on the slack
        n_tr = NX * N
        tr = self.vals[self.blocks["trust"]]
        tr[:n_tr] = 1.0
        tr[n_tr:2 * n_tr] = -1.0
        tr[2 * n_tr:] = 1.0
        self.vals[self.blocks["trust"]] = tr
        # attitude rows: vector part of q_goal^* (x) q_N
        # terminal attitude: |vec(q_goal^* (x) q_N)|_inf <= sin(tol/2)/sqrt(3), the inscribed cube (rotation
        # costs are tiny, so the cube's conservatism costs nothing measurable and keeps OSQP fast)
        Lg = left_matrix(conjugate(pb.goal.orientation))[:3]
        self.vals[self.blocks["att"]] = Lg.ravel()
        ra = self.row_blocks["att"]
        s_att = np.sin(pb.goal_attitude_tolerance / 2) / np.sqrt(3.0)
        self.l[ra], self.u[ra] = -s_att, s_att
        # terminal position: d_i . (r_N - r_goal) <= delta cos(cover), in scaled r = off + L r~
        self.vals[self.blocks["goal_ball"]] = BALL_DIRECTIONS.ravel()
        rb_ = self.row_blocks["goal_ball"]
        self.l[rb_] = -INF
        #: the goal polytope in scaled coordinates: ``center + radius * {p : BALL_DIRECTIONS p <= 1}``
        self.goal_center = (pb.goal.position - sc.x_offset[R]) / sc.length
        self.goal_radius = pb.goal_position_tolerance * BALL_INSCRIBED / sc.length
        self.u[rb_] = (pb.goal_position_tolerance * BALL_INSCRIBED
                       + BALL_DIRECTIONS @ (pb.goal.position - sc.x_offset[R])) / sc.length
        # fixed norm directions; tangent rows start as the first axis (redundant) until linearised
        nd = NORM_DIRECTIONS.shape[0] + 1
        dirs = np.vstack([NORM_DIRECTIONS, [1.0, 0.0, 0.0]])
        for name, limit, scale in (("norm_v", lim.v_max, sc.x_scale[3]), ("norm_w", lim.w_max, sc.x_scale[10]),
                                   ("norm_f", lim.f_max, sc.u_scale[0]), ("norm_m", lim.m_max, sc.u_scale[3])):
            blk = self.vals[self.blocks[name]].reshape(-1, nd, 3)
            blk[:] = dirs
            self.vals[self.blocks[name]] = blk.ravel()
            rows = self.row_blocks[name]
            b = limit / scale
            lo = np.full((blk.shape[0], nd), -b)
            lo[:, -1] = -INF
            self.l[rows] = lo.ravel()
            self.u[rows] = b
        self.slack_rows = self.row_blocks["slack"]
        self.l[self.slack_rows], self.u[self.slack_rows] = 0.0, INF
        # variable bounds (physical, then scaled)
        xlo = np.full((N + 1, NX), -np.inf)
        xhi = np.full((N + 1, NX), np.inf)
        keep = env.keep_in
        ends = np.stack([pb.start.position, pb.goal.position])
        xlo[1:, R] = np.minimum(keep.lo + pb.robot_radius + KEEPIN_MARGIN, ends.min(axis=0))
        xhi[1:, R] = np.maximum(keep.hi - pb.robot_radius - KEEPIN_MARGIN, ends.max(axis=0))
        xlo[1:, V], xhi[1:, V] = -lim.v_max, lim.v_max
        xlo[1:, Q], xhi[1:, Q] = -1.0, 1.0
        xlo[1:, W], xhi[1:, W] = -lim.w_max, lim.w_max
        box = pb.goal_position_tolerance  # the cube around the ball; the ball rows do the rest
        xlo[N, R] = np.maximum(xlo[N, R], pb.goal.position - box)
        xhi[N, R] = np.minimum(xhi[N, R], pb.goal.position + box)
        xlo[N, V], xhi[N, V] = 0.0, 0.0
        xlo[N, W], xhi[N, W] = 0.0, 0.0
        ulo = np.tile(-np.r_[np.full(3, lim.f_max), np.full(3, lim.m_max)], (N, 1))
        uhi = -ulo
        if env.planar:
            for arr_lo, arr_hi, idx, val in ((xlo, xhi, 2, env.plane_z), (xlo, xhi, 5, 0.0), (xlo, xhi, 6, 0.0),
                                             (xlo, xhi, 7, 0.0), (xlo, xhi, 10, 0.0), (xlo, xhi, 11, 0.0)):
                arr_lo[1:, idx] = val
                arr_hi[1:, idx] = val
            ulo[:, [2, 3, 4]] = 0.0
            uhi[:, [2, 3, 4]] = 0.0
        x0 = pb.start.as_vector()
        xlo[0], xhi[0] = x0, x0
        with np.errstate(invalid="ignore"):
            xlo_s, xhi_s = sc.scale_x(xlo), sc.scale_x(xhi)
        rb = self.row_blocks["bounds"]
        lo = np.concatenate([xlo_s.ravel(), (ulo / sc.u_scale).ravel()])
        hi = np.concatenate([xhi_s.ravel(), (uhi / sc.u_scale).ravel()])
        self.l[rb] = np.nan_to_num(lo, neginf=-INF, posinf=INF)
        self.u[rb] = np.nan_to_num(hi, neginf=-INF, posinf=INF)
        # cost: 1/2 z^T P z with P = 2 R S_u^2 dt / (F_max^2 T), R = I
        diag = np.zeros(self.nz)
        j_scale = lim.f_max ** 2 * pb.dt  # a knot at full force costs 1
        diag[self.off_u:self.off_tr] = np.tile(2.0 * sc.u_scale ** 2 * pb.dt / j_scale, N)
        self.cost_scale = j_scale
        self.P = sp.diags(diag, format="csc")
        self.q = np.zeros(self.nz)

    # ------------------------------------------------------------------ per-iteration values
    def _fill(self, lin: Linearization, trust_region: float, penalty: float) -> None:
        sc, N = self.scaling, self.N
        xs, us = sc.x_scale, sc.u_scale
        # dynamics in scaled variables: xs_{k+1} - S^-1 Ad S xs_k - S^-1 Bd Su us_k = S^-1 (c + Ad off - off)
        ar, ac = AD_PATTERN
        br, bc = BD_PATTERN
        self.vals[self.blocks["dyn_A"]] = -(lin.Ad[:, ar, ac] * xs[ac] / xs[ar]).ravel()
        self.vals[self.blocks["dyn_B"]] = -(lin.Bd[:, br, bc] * us[bc] / xs[br]).ravel()
        c = lin.psi - np.einsum("kij,kj->ki", lin.Ad, lin.x_ref[:-1]) - np.einsum("kij,kj->ki", lin.Bd, lin.u_ref)
        off = sc.x_offset
        rhs = (c + lin.Ad @ off - off) / xs
        rd = self.row_blocks["dyn"]
        self.l[rd] = rhs.ravel()
        self.u[rd] = rhs.ravel()
        # tangent planes of the norm polytopes at the reference
        nd = NORM_DIRECTIONS.shape[0] + 1
        for name, ref in (("norm_v", lin.x_ref[1:, V]), ("norm_w", lin.x_ref[1:, W]),
                          ("norm_f", lin.u_ref[:, 0:3]), ("norm_m", lin.u_ref[:, 3:6])):
            norm = np.linalg.norm(ref, axis=1, keepdims=True)
            tangent = np.where(norm > 1e-9, ref / np.maximum(norm, 1e-300), np.array([1.0, 0.0, 0.0]))
            blk = self.vals[self.blocks[name]].reshape(-1, nd, 3)
            blk[:, -1, :] = tangent
            self.vals[self.blocks[name]] = blk.ravel()
        # trust region bounds around the scaled reference
        xr = sc.scale_x(lin.x_ref[1:]).ravel()
        n_tr = NX * N
        rt = self.row_blocks["trust"]
        lo, hi = self.l[rt], self.u[rt]
        hi[:n_tr], lo[:n_tr] = xr + trust_region, -INF
        lo[n_tr:], hi[n_tr:] = xr - trust_region, INF
        self.l[rt], self.u[rt] = lo, hi
        # keep-out rows: n . r~ + s~ >= (d_safe - sd + n . (r_ref - off)) / L
        if self.n_obs:
            n = lin.sd_grad.reshape(-1, 3)
            obs_vals = self.vals[self.blocks["obs"]].reshape(-1, 4)
            obs_vals[:, :3] = n
            obs_vals[:, 3] = KEEPOUT_SCALE / sc.length
            self.vals[self.blocks["obs"]] = obs_vals.ravel()
            rref = np.repeat(lin.x_ref[1:, R], self.n_obs, axis=0)
            rhs = (self.problem.safe_distance - lin.sd.ravel() + np.sum(n * (rref - off[R]), axis=1)) / sc.length
            ro = self.row_blocks["obs"]
            self.l[ro], self.u[ro] = rhs, INF
        # penalty weight on all slacks
        self.q[self.off_tr:] = penalty

    def update(self, lin: Linearization, trust_region: float, penalty: float, estimate_duals: bool = False) -> None:
        """New reference: rewrite values in place. ``estimate_duals``: restart OSQP from the last
        solution with the multipliers of *this* QP at it (:meth:`estimate_duals`) instead of the
        previous QP's, which the new linearisation has made stale."""
        self._fill(lin, trust_region, penalty)
        ax = self.vals[self.perm]
        t0 = time.perf_counter()
        self.solver.update(q=self.q, l=self.l, u=self.u, Ax=ax)
        self.osqp_time_s += time.perf_counter() - t0
        if estimate_duals and self._last_z is not None:
            y = self.estimate_duals(self._last_z)
            t0 = time.perf_counter()
            self.solver.warm_start(x=self._last_z, y=y)
            self.osqp_time_s += time.perf_counter() - t0

    def update_weights(self, trust_region: float, penalty: float, lin: Linearization) -> None:
        """Cheaper update after a rejection: only bounds and costs change (the reference is kept)."""
        xr = self.scaling.scale_x(lin.x_ref[1:]).ravel()
        n_tr = NX * self.N
        rt = self.row_blocks["trust"]
        lo, hi = self.l[rt], self.u[rt]
        hi[:n_tr] = xr + trust_region
        lo[n_tr:] = xr - trust_region
        self.l[rt], self.u[rt] = lo, hi
        self.q[self.off_tr:] = penalty
        t0 = time.perf_counter()
        self.solver.update(q=self.q, l=self.l, u=self.u)
        self.osqp_time_s += time.perf_counter() - t0

    def set_tolerance(self, eps_abs: float, eps_rel: float) -> None:
        """OSQP's termination tolerances for the next solves (the factorisation is kept)."""
        self.solver.update_settings(eps_abs=eps_abs, eps_rel=eps_rel)

    def warm_start_from(self, x: np.ndarray, u: np.ndarray, estimate_duals: bool = True,
                        equality_start: bool = False) -> bool:
        """Warm start the first QP of a plan from a physical trajectory; True if the equality start was used.

        The primal part is the trajectory (slacks zero). The dual part is :meth:`estimate_duals` of
        it, or zero. Without duals ADMM spends ~1000 iterations rediscovering the multipliers even
        from the exact solution (``bench/learning/dual_probe.json``). With ``equality_start`` (and
        ``estimate_duals``) ADMM starts from :meth:`equality_start` of the trajectory instead, where
        that system is regular and the Newton point is no farther from the QP's feasible set than the
        trajectory (:meth:`primal_residual`); a near-solution guess keeps its own point.
        """
        z = self.variables_from(x, u)
        start = self.equality_start(z) if (equality_start and estimate_duals) else None
        if start is not None:
            a = self._matrix()
            if self.primal_residual(start[0], a) > self.primal_residual(z, a):
                start = None  # a guess already nearer the QP's feasible set (a near-solution) keeps its point
        if start is not None:
            z, y = start
        else:
            y = self.estimate_duals(z) if estimate_duals else np.zeros(self.n_rows)
        t0 = time.perf_counter()
        self.solver.warm_start(x=z, y=y)
        self.osqp_time_s += time.perf_counter() - t0
        return start is not None

    def variables_from(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The QP's (scaled) variable vector of a physical trajectory, slacks zero: the inverse of
        what :meth:`solve` unpacks."""
        z = np.zeros(self.nz)
        z[: self.nX] = self.scaling.scale_x(x).ravel()
        z[self.off_u: self.off_tr] = (u / self.scaling.u_scale).ravel()
        return z

    def primal_residual(self, z: np.ndarray, a: sp.spmatrix | None = None) -> float:
        """OSQP's primal residual at ``z``: the largest distance of a row ``A z`` outside ``[l, u]``
        (``a``: the current constraint matrix, when the caller has it already)."""
        az = (self._matrix() if a is None else a) @ z
        return float(np.max(np.maximum(az - self.u, 0.0) + np.maximum(self.l - az, 0.0)))

    def _row_activity(self, az: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows that are equalities, and inequality rows at (or past) their upper / lower bound at
        ``A z = az`` within ``DUAL_ACTIVE_TOL``: the active set both starts of the first QP use."""
        lo, hi = self.l, self.u
        equality = (hi - lo) <= 1e-12 * (1.0 + np.abs(lo))
        tol = DUAL_ACTIVE_TOL * (1.0 + np.abs(az))
        return equality, ~equality & (az >= hi - tol), ~equality & (az <= lo + tol)

    def equality_start(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Primal-dual start for ADMM: the QP's equality-constrained Newton point nearest the guess ``z``.

        Minimises the QP's cost plus ``EQUALITY_START_PROXIMAL/2 |z' - z|^2`` subject to its
        equality rows (dynamics, initial state, terminal rest, planar fixes), slacks at zero, the
        rows active at ``z`` (as in :meth:`estimate_duals`) held at their bounds, and the terminal
        position, where the guess ends it at the goal, moved to the goal ball's vertex that the
        held position's multiplier pulls towards (:meth:`_goal_vertex`: the QP's solution ends on
        the ball's surface, and a start held at its centre spreads the terminal multiplier, the
        largest of the QP's, over the wrong rows), and the terminal attitude rows, which a guess
        ending at the goal attitude has inside their box, onto the face their multiplier pulls
        towards (a start that holds them inside with a multiplier is no KKT point of the QP, and ADMM
        spends thousands of iterations leaving it): one sparse KKT solve with the terminal pose held,
        one with it moved, repeated (at most 4 more times) without the held rows whose multiplier
        has the wrong sign. The result obeys the linearised dynamics exactly and spends the least
        control effort doing so, which is what the first QP's solution does where the rows held are
        the ones binding there; at the QP's solution it returns that solution and its multipliers,
        and without a box in the way it is the QP's solution and multipliers from any guess
        (``test_equality_start``). The KKT multipliers are the start's duals (where no vertex is
        found, a held terminal position's are written onto the goal-ball rows by nonnegative least
        squares). ADMM's first QP then starts near its solution instead of at a guess that violates
        the linearised dynamics (measured:
        ``bench/README.md``, "Equality-constrained start"). None if the guess is not finite or the
        system is (near-)singular; the caller then falls back to :meth:`estimate_duals`.
        """
        if not np.all(np.isfinite(z)):
            return None
        a = sp.csr_matrix(self._matrix())
        lo, hi = self.l, self.u
        az = a @ z
        equality, at_upper, at_lower = self._row_activity(az)
        at_upper[self.slack_rows] = False
        at_lower[self.slack_rows] = False
        held = np.zeros_like(equality)
        held[self.slack_rows] = True
        goal_rows = self.row_blocks["bounds"].start + NX * self.N + np.arange(3)
        ball = self.row_blocks["goal_ball"]
        att = np.arange(self.row_blocks["att"].start, self.row_blocks["att"].stop)
        hold_goal = not (at_upper[ball].any() or at_lower[goal_rows].any() or at_upper[goal_rows].any())
        held[att] = ~(at_upper[att] | at_lower[att])
        if hold_goal:
            held[goal_rows] = True
        y = np.zeros(self.n_rows)
        # P is diagonal (the control cost)
        system = _HeldRowKKT(self.P.diagonal() + EQUALITY_START_PROXIMAL, a, EQUALITY_START_REGULARISATION)
        r_primal = EQUALITY_START_PROXIMAL * z - self.q
        released = False
        for _ in range(6):
            target = np.where(equality | at_lower, lo, np.where(at_upper, hi, az))  # held rows: where z has them
            target[self.slack_rows] = 0.0
            idx = np.flatnonzero(equality | held | at_upper | at_lower)
            try:
                with warnings.catch_warnings(), np.errstate(all="ignore"):
                    warnings.simplefilter("ignore", spla.MatrixRankWarning)
                    x_start, y_held = system.solve(idx, r_primal, target[idx])
            except (RuntimeError, np.linalg.LinAlgError):
                return None  # (near-)singular
            if not (np.all(np.isfinite(x_start)) and np.all(np.isfinite(y_held))) \
                    or np.max(np.abs(y_held)) > EQUALITY_START_MAX_DUAL:
                return None
            y[:] = 0.0
            y[idx] = y_held
            sign_tol = EQUALITY_START_SIGN_TOL * max(1.0, float(np.max(np.abs(y))))
            if not released:  # the terminal pose moves to where the held multipliers pull it
                released, moved = True, False
                pulled = att[held[att] & (np.abs(y[att]) > sign_tol)]
                if pulled.size:  # attitude rows held inside their box with a multiplier: onto its face
                    held[pulled] = False
                    at_upper[pulled[y[pulled] > 0]] = True
                    at_lower[pulled[y[pulled] < 0]] = True
                    moved = True
                vertex = self._goal_vertex(y[goal_rows], lo[goal_rows], hi[goal_rows]) if hold_goal else None
                if vertex is not None:  # end on the ball's vertex the held multiplier pulls towards instead
                    hold_goal, held[goal_rows] = False, False
                    at_upper[ball.start + np.flatnonzero(vertex)] = True
                    moved = True
                if moved:
                    continue
            wrong = (at_upper & (y < -sign_tol)) | (at_lower & (y > sign_tol))  # the row would rather leave its bound
            wrong[ball] = False  # the terminal vertex stays: without it the terminal position would be free
            if not wrong.any():
                break
            y[wrong] = 0.0  # what is left if this was the last pass
            at_upper &= ~wrong
            at_lower &= ~wrong
        np.maximum(y[ball], 0.0, out=y[ball])
        if hold_goal:
            # the terminal position's multiplier belongs to the goal-ball rows (upper bounds: y >= 0)
            y[ball], _ = nnls(BALL_DIRECTIONS.T, y[goal_rows])
            y[goal_rows] = 0.0
        return x_start, y

    def _goal_vertex(self, pull: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray | None:
        """Goal-ball rows tight where a terminal position held at the goal would go if released.

        ``pull`` is the held position's multiplier: the first-order gain in cost per (scaled) metre
        the terminal position moves; ``lower``/``upper`` its bounds (keep-in box, a planar robot's fixed
        height). The QP's solution ends where the ball's polytope is furthest along the pull (a linear
        programme over 3 variables: the ball is 1 cm wide, so the cost's curvature across it is
        negligible), normally at a vertex, where three rows, or two and a fixed height, are tight.
        None if the pull is zero (the goal is where the cost wants to end) or the programme fails.
        """
        if not np.any(pull):
            return None
        bound = self.u[self.row_blocks["goal_ball"]]
        lower, upper = np.maximum(lower, -1e9), np.minimum(upper, 1e9)
        x = self._goal_polytope_vertex(pull, lower, upper)
        if x is None:  # a bound cuts the polytope (a goal by the keep-in wall): the linear programme
            box = list(zip(lower, upper, strict=True))
            lp = linprog(-pull, A_ub=BALL_DIRECTIONS, b_ub=bound, bounds=box, method="highs")
            if lp.status != 0:
                return None
            x = lp.x
        return BALL_DIRECTIONS @ x >= bound - 1e-9 * (1.0 + np.abs(bound))

    def _goal_polytope_vertex(self, pull: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray | None:
        """The goal polytope's vertex furthest along ``pull`` where no bound cuts the polytope (the
        usual case: the programme's optimum is then a vertex of the polytope itself, or of its
        cross-section at the goal's height for a planar robot), else None."""
        center, radius = self.goal_center, self.goal_radius
        fixed = upper - lower <= 1e-12 * (1.0 + np.abs(lower))
        if not fixed.any():
            vertices = BALL_VERTICES
        elif np.array_equal(fixed, [False, False, True]) and abs(lower[2] - center[2]) <= 1e-9 * (1.0 + abs(center[2])):
            vertices = BALL_VERTICES_PLANAR
        else:
            return None
        points = center + radius * vertices
        tol = 1e-9 * (1.0 + np.abs(center))
        free = ~fixed
        if np.any(points[:, free] < lower[free] - tol[free]) or np.any(points[:, free] > upper[free] + tol[free]):
            return None
        return points[int(np.argmax(points @ pull))]

    def estimate_duals(self, z: np.ndarray, passes: int = 3) -> np.ndarray:
        """Multipliers that make a primal point ``z`` (scaled) as close to KKT-stationary as possible.

        Rows that are equalities, or active or violated at ``z`` (within ``DUAL_ACTIVE_TOL``), get
        the least-squares solution of ``P z + q + A_act^T y = 0``; all other rows get zero
        (complementary slackness). A multiplier with the wrong sign for its bound (OSQP: ``y >= 0``
        at an upper bound, ``y <= 0`` at a lower one) drops its row and the system is solved again,
        at most ``passes`` times; leftover wrong signs are zeroed. At a KKT point of the QP this
        returns its multipliers; near one (a good guess), close to them. One sparse factorisation
        of ``A_act A_act^T`` per pass: a few ms at N = 40. A non-finite ``z`` gets zero multipliers.
        """
        if not np.all(np.isfinite(z)):
            return np.zeros(self.n_rows)
        a = sp.csr_matrix(self._matrix())
        az = a @ z
        grad = self.P @ z + self.q
        equality, at_upper, at_lower = self._row_activity(az)
        active = equality | at_upper | at_lower
        y = np.zeros(self.n_rows)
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
            y = np.zeros(self.n_rows)
        return y

    def solve(self) -> QPSolution:
        t0 = time.perf_counter()
        res = self.solver.solve(raise_error=False)
        self.osqp_time_s += time.perf_counter() - t0
        info = res.info
        status = _map_status(info.status_val)
        osqp_time, self.osqp_time_s = self.osqp_time_s, 0.0
        z = res.x
        self._last_z = None
        if z is None or not np.all(np.isfinite(z)):
            z = np.full(self.nz, np.nan)
            if status in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE):
                status = QPStatus.ERROR
        else:
            self._last_z = np.array(z)
        N, sc = self.N, self.scaling
        x = sc.unscale_x(z[: self.nX].reshape(N + 1, NX))
        u = z[self.off_u: self.off_tr].reshape(N, NU) * sc.u_scale
        return QPSolution(status=status, x=x, u=u, trust_slack=z[self.off_tr: self.off_ob],
                          obstacle_slack=z[self.off_ob:].reshape(N, self.n_obs), iterations=int(info.iter),
                          osqp_time_s=osqp_time, objective=float(info.obj_val))
