"""The equality-constrained start of the first QP: a primal-dual point for ADMM near the QP's solution.

The guess's Newton point under the QP's equality rows (and the rows active at the guess), with the
terminal pose moved to where the multipliers pull it; see :func:`equality_start`.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import linprog, nnls  # at import: the first plan should not pay for loading them

from planner_scp.scp.qp.assembly import QPValues
from planner_scp.scp.qp.duals import row_activity
from planner_scp.scp.qp.kkt import HeldRowKKT
from planner_scp.scp.qp.layout import QPLayout
from planner_scp.scp.qp.polytopes import BALL_DIRECTIONS, BALL_VERTICES, BALL_VERTICES_PLANAR

#: proximal weight of the equality-constrained start: keeps the variables the cost leaves free
#: (states, slacks) at the guess where the constraints do too
EQUALITY_START_PROXIMAL = 1e-6
#: dual regularisation of its KKT system (the equality rows include dependent pairs: a bound and a
#: dynamics row fixing the same x_0 component)
EQUALITY_START_REGULARISATION = 1e-9
#: a held row's multiplier of the wrong sign smaller than this (relative to the largest) is rounding, not a
#: row that would leave its bound: the regularisation above leaves ~1e-7 on dependent rows
EQUALITY_START_SIGN_TOL = 1e-6
#: a multiplier of the equality-constrained start beyond this means a (near-)singular KKT system
EQUALITY_START_MAX_DUAL = 1e6


def equality_start(layout: QPLayout, values: QPValues, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Primal-dual start for ADMM: the QP's equality-constrained Newton point nearest the guess ``z``.

    Minimises the QP's cost plus ``EQUALITY_START_PROXIMAL/2 |z' - z|^2`` subject to its
    equality rows (dynamics, initial state, terminal rest, planar fixes), slacks at zero, the
    rows active at ``z`` (as in :func:`~planner_scp.scp.qp.duals.estimate_duals`) held at their bounds, and the terminal
    position, where the guess ends it at the goal, moved to the goal ball's vertex that the
    held position's multiplier pulls towards (:func:`goal_vertex`: the QP's solution ends on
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
    the linearised dynamics (docs/benchmarks.md). None if the guess is not finite or the
    system is (near-)singular; the caller then falls back to the multiplier estimate.
    """
    if not np.all(np.isfinite(z)):
        return None
    a = sp.csr_matrix(layout.matrix(values.vals))
    lo, hi = values.l, values.u
    az = a @ z
    equality, at_upper, at_lower = row_activity(values, az)
    at_upper[layout.slack_rows] = False
    at_lower[layout.slack_rows] = False
    held = np.zeros_like(equality)
    held[layout.slack_rows] = True
    goal_rows = layout.goal_rows
    ball = layout.row_blocks["goal_ball"]
    att = np.arange(layout.row_blocks["att"].start, layout.row_blocks["att"].stop)
    hold_goal = not (at_upper[ball].any() or at_lower[goal_rows].any() or at_upper[goal_rows].any())
    held[att] = ~(at_upper[att] | at_lower[att])
    if hold_goal:
        held[goal_rows] = True
    y = np.zeros(layout.n_rows)
    # P is diagonal (the control cost)
    system = HeldRowKKT(values.P.diagonal() + EQUALITY_START_PROXIMAL, a, EQUALITY_START_REGULARISATION)
    r_primal = EQUALITY_START_PROXIMAL * z - values.q
    released = False
    for _ in range(6):
        target = np.where(equality | at_lower, lo, np.where(at_upper, hi, az))  # held rows: where z has them
        target[layout.slack_rows] = 0.0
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
            vertex = goal_vertex(layout, values, y[goal_rows], lo[goal_rows], hi[goal_rows]) if hold_goal else None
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

def goal_vertex(layout: QPLayout, values: QPValues, pull: np.ndarray, lower: np.ndarray,
                upper: np.ndarray) -> np.ndarray | None:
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
    bound = values.u[layout.row_blocks["goal_ball"]]
    lower, upper = np.maximum(lower, -1e9), np.minimum(upper, 1e9)
    x = goal_polytope_vertex(values, pull, lower, upper)
    if x is None:  # a bound cuts the polytope (a goal by the keep-in wall): the linear programme
        box = list(zip(lower, upper, strict=True))
        lp = linprog(-pull, A_ub=BALL_DIRECTIONS, b_ub=bound, bounds=box, method="highs")
        if lp.status != 0:
            return None
        x = lp.x
    return BALL_DIRECTIONS @ x >= bound - 1e-9 * (1.0 + np.abs(bound))

def goal_polytope_vertex(values: QPValues, pull: np.ndarray, lower: np.ndarray,
                         upper: np.ndarray) -> np.ndarray | None:
    """The goal polytope's vertex furthest along ``pull`` where no bound cuts the polytope (the
    usual case: the programme's optimum is then a vertex of the polytope itself, or of its
    cross-section at the goal's height for a planar robot), else None."""
    center, radius = values.goal_center, values.goal_radius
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
