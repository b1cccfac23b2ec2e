"""Index layout and sparsity pattern of the subproblem: which variable and row is where, and which
entries of ``A`` are structurally non-zero.

Decision vector ``z = [x_0..x_N, u_0..u_{N-1}, s_tr_1..s_tr_N, s_obs_(k,j)]``. Row blocks, in order:
``bounds`` (identity on the variables that have a bound of their own: :func:`bounded_variables`), ``dyn`` (``x_{k+1} - Ad_k x_k - Bd_k u_k``), ``att`` (terminal
attitude, 3 rows), ``goal_ball`` (terminal position polytope), ``norm_v``/``norm_w``/``norm_f``/
``norm_m`` (the cube plus a tangent row per vector and knot), ``trust`` (``x -/+ s_tr``), ``obs``
(keep-out, ``n . r_k + s_kj``) and ``slack`` (``s >= 0``).

The layout depends only on N, the obstacle count and whether the robot is planar, so :func:`layout_for` builds it once and shares
the same read-only :class:`QPLayout` between plans; values and bounds are each plan's own
(:mod:`planner_scp.scp.qp.assembly`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

from planner_scp.core.dynamics import NU, NX, Q, R, V, W
from planner_scp.core.polytopes import BALL_DIRECTIONS, NORM_DIRECTIONS

# structural non-zeros of the discrete Jacobians (see core.dynamics.discretize)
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


#: (rows, columns) of the entries of one knot's Ad and Bd that can be non-zero
AD_PATTERN = _pattern(_AD_BLOCKS)
BD_PATTERN = _pattern(_BD_BLOCKS)
#: rows per vector and knot of a norm polytope: the fixed directions plus the tangent row
NORM_ROWS = NORM_DIRECTIONS.shape[0] + 1
#: most (N, obstacle count) layouts kept
LAYOUT_CACHE_SIZE = 16


#: state components a planar robot keeps fixed (height, out-of-plane velocity, roll/pitch quaternion
#: components and rates) and the controls it does not have (vertical force, roll and pitch moments)
PLANAR_FIXED_STATES = (2, 5, 6, 7, 10, 11)
PLANAR_FIXED_CONTROLS = (2, 3, 4)


def bounded_variables(num_knots: int, planar: bool) -> np.ndarray:
    """Indices in ``z`` (sorted) of the variables with a bound row: the initial state, the positions
    (keep-in box), the terminal velocity and rate (rest), and a planar robot's fixed components.

    The limits on ``v``, ``w``, ``F`` and ``M`` are the norm polytopes' rows and the goal's the goal
    polytope's, so they get no bound row of their own: a duplicate row doubles an active constraint,
    which leaves the multipliers undetermined and makes the KKT systems of the Newton start singular,
    and an unbounded row costs ADMM time for nothing.
    """
    N = num_knots
    k = np.arange(1, N + 1)
    parts = [np.arange(NX), state_index(k, np.arange(3)).ravel(), state_index(N, np.r_[3:6, 10:13]).ravel()]
    if planar:
        parts.append(state_index(k, np.asarray(PLANAR_FIXED_STATES)).ravel())
        parts.append(control_index(NX * (N + 1), np.arange(N), np.asarray(PLANAR_FIXED_CONTROLS)).ravel())
    return np.unique(np.concatenate(parts))


def state_index(k: ArrayLike, i: ArrayLike) -> np.ndarray:
    """Index in ``z`` of state component ``i`` at knot ``k`` (broadcast over both)."""
    return NX * np.asarray(k)[..., None] + np.asarray(i)


def control_index(off_u: int, k: ArrayLike, j: ArrayLike) -> np.ndarray:
    """Index in ``z`` of control component ``j`` of interval ``k``, controls starting at ``off_u``."""
    return off_u + NU * np.asarray(k)[..., None] + np.asarray(j)


@dataclass(frozen=True, eq=False)
class QPLayout:
    """Variable offsets, row blocks and the COO -> CSC map of ``A`` for one (N, obstacle count).

    ``blocks[name]`` is the range of block ``name``'s entries in the COO value vector,
    ``row_blocks[name]`` its rows; ``perm`` maps COO order to CSC data order.
    """

    N: int
    n_obs: int
    planar: bool
    trust_rows: bool
    bound_vars: np.ndarray  # the variables of the bound rows, in row order (bounded_variables)
    nX: int
    off_u: int
    off_tr: int
    off_ob: int
    nz: int
    n_rows: int
    blocks: Mapping[str, slice]
    row_blocks: Mapping[str, slice]
    coo_rows: np.ndarray
    coo_cols: np.ndarray
    perm: np.ndarray
    csc_indices: np.ndarray
    csc_indptr: np.ndarray

    @property
    def nnz(self) -> int:
        return self.coo_rows.size

    @property
    def slack_rows(self) -> slice:
        return self.row_blocks["slack"]

    @property
    def goal_rows(self) -> np.ndarray:
        """The bound rows of the terminal position r_N."""
        return self.bound_rows(state_index(self.N, np.arange(3)))

    def bound_rows(self, variables: np.ndarray) -> np.ndarray:
        """The bound rows of ``variables`` (each must have one)."""
        return self.row_blocks["bounds"].start + np.searchsorted(self.bound_vars, variables)

    def matrix(self, vals: np.ndarray) -> sp.csc_matrix:
        """``A`` with the COO values ``vals``."""
        return sp.csc_matrix((vals[self.perm], self.csc_indices, self.csc_indptr), shape=(self.n_rows, self.nz))


def layout_for(num_knots: int, n_obs: int, planar: bool = False, trust_rows: bool = True) -> QPLayout:
    """The layout for N = ``num_knots``, ``n_obs`` keep-out boxes, a planar robot or not, with or without
    the trust-region rows (built once, then shared). Without them the trust-region slacks stay variables
    (held at zero by their cost), so both layouts index ``z`` alike."""
    return _layout(int(num_knots), int(n_obs), bool(planar), bool(trust_rows))


@lru_cache(maxsize=LAYOUT_CACHE_SIZE)
def _layout(num_knots: int, n_obs: int, planar: bool, trust_rows: bool) -> QPLayout:
    N = num_knots
    nX = NX * (N + 1)
    off_u = nX
    off_tr = off_u + NU * N
    off_ob = off_tr + N
    nz = off_ob + N * n_obs
    xi = state_index

    def ui(k: ArrayLike, j: ArrayLike) -> np.ndarray:
        return control_index(off_u, k, j)

    rows, cols = [], []
    blocks: dict[str, slice] = {}
    row_blocks: dict[str, slice] = {}
    nrow = 0
    nnz = 0

    def add(name: str, r: np.ndarray, c: np.ndarray, n_rows: int) -> None:
        nonlocal nrow, nnz
        rows.append(r.ravel() + nrow)
        cols.append(c.ravel())
        blocks[name] = slice(nnz, nnz + r.size)
        row_blocks[name] = slice(nrow, nrow + n_rows)
        nnz += r.size
        nrow += n_rows

    # bounds: identity on the variables with a bound of their own
    bound_vars = bounded_variables(N, planar)
    add("bounds", np.arange(bound_vars.size), bound_vars, bound_vars.size)
    # dynamics: rows 13k..13k+12 for k = 0..N-1
    k = np.arange(N)
    r_next = (NX * k[:, None] + np.arange(NX)).ravel()
    c_next = xi(k + 1, np.arange(NX)).ravel()
    ar, ac = AD_PATTERN
    r_a = (NX * k[:, None] + ar).ravel()
    c_a = xi(k, ac).ravel()
    br, bc = BD_PATTERN
    r_b = (NX * k[:, None] + br).ravel()
    c_b = ui(k, bc).ravel()
    add("dyn_next", r_next, c_next, 0)
    add("dyn_A", r_a, c_a, 0)
    add("dyn_B", r_b, c_b, NX * N)
    row_blocks["dyn"] = slice(row_blocks["dyn_B"].start, row_blocks["dyn_B"].stop)
    # terminal attitude: 3 rows x 4 quaternion components of x_N
    nb = BALL_DIRECTIONS.shape[0]
    add("att", np.repeat(np.arange(3), 4), np.tile(xi(N, np.arange(6, 10)).ravel(), 3), 3)
    add("goal_ball", np.repeat(np.arange(nb), 3), np.tile(xi(N, np.arange(3)).ravel(), nb), nb)
    # norm polytopes: NORM_ROWS rows per vector per knot
    for name, first_cols in (("norm_v", xi(np.arange(1, N + 1), np.arange(3, 6))),
                             ("norm_w", xi(np.arange(1, N + 1), np.arange(10, 13))),
                             ("norm_f", ui(np.arange(N), np.arange(0, 3))),
                             ("norm_m", ui(np.arange(N), np.arange(3, 6)))):
        n_vec = first_cols.shape[0]
        r = np.repeat(np.arange(n_vec * NORM_ROWS), 3)
        c = np.repeat(first_cols, NORM_ROWS, axis=0).ravel()
        add(name, r, c, n_vec * NORM_ROWS)
    # trust region: for k = 1..N, each of 13 components: x - s <= xr + D and x + s >= xr - D
    kk = np.arange(1, N + 1)
    xcols = xi(kk, np.arange(NX)).ravel()
    scols = np.repeat(off_tr + kk - 1, NX)
    n_tr = NX * N
    r = np.concatenate([np.arange(n_tr), np.arange(n_tr), n_tr + np.arange(n_tr), n_tr + np.arange(n_tr)])
    c = np.concatenate([xcols, scols, xcols, scols])
    if trust_rows:
        add("trust", r, c, 2 * n_tr)
    # keep-out: row (k, j): n . r_k + s_kj
    if n_obs:
        kj_k = np.repeat(kk, n_obs)
        kj_j = np.tile(np.arange(n_obs), N)
        rcols = xi(kj_k, np.arange(3))
        r = np.repeat(np.arange(N * n_obs), 4)
        c = np.column_stack([rcols, off_ob + (kj_k - 1) * n_obs + kj_j]).ravel()
        add("obs", r, c, N * n_obs)
    # slacks >= 0
    n_s = nz - off_tr
    add("slack", np.arange(n_s), off_tr + np.arange(n_s), n_s)
    coo_rows = np.concatenate(rows)
    coo_cols = np.concatenate(cols)
    # permutation COO -> CSC data order (no duplicate entries by construction)
    marker = sp.csc_matrix((np.arange(1, coo_rows.size + 1, dtype=float), (coo_rows, coo_cols)), shape=(nrow, nz))
    marker.sort_indices()
    if marker.nnz != coo_rows.size:
        raise AssertionError("duplicate entries in the QP pattern")
    perm = marker.data.astype(np.int64) - 1
    csc_indices, csc_indptr = marker.indices.copy(), marker.indptr.copy()
    for arr in (coo_rows, coo_cols, perm, csc_indices, csc_indptr, bound_vars):
        arr.setflags(write=False)
    return QPLayout(N=N, n_obs=n_obs, planar=planar, trust_rows=trust_rows, bound_vars=bound_vars, nX=nX, off_u=off_u, off_tr=off_tr, off_ob=off_ob, nz=nz, n_rows=nrow,
                    blocks=MappingProxyType(blocks), row_blocks=MappingProxyType(row_blocks), coo_rows=coo_rows,
                    coo_cols=coo_cols, perm=perm, csc_indices=csc_indices, csc_indptr=csc_indptr)
