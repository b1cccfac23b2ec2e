"""Values of the subproblem (paper eq. 2): the entries of ``A``, the bounds ``l``, ``u`` and the cost
``P``, ``q``, written into arrays laid out by :mod:`planner_scp.scp.qp.layout`.

Constraint rows (``l <= A z <= u``), all in the scaled units of :class:`~planner_scp.core.scaling.Scaling`:

* bounds   the initial state, the keep-in box shrunk by the robot radius + 1 cm, zero terminal
           velocity and rate, a planar robot's fixed components (only variables with a bound of
           their own get a row: :func:`~planner_scp.scp.qp.layout.bounded_variables`);
* dynamics ``x_{k+1} = psi_k + Ad_k (x_k - xr_k) + Bd_k (u_k - ur_k)`` (hard);
* terminal ``||r_N - r_goal|| <= delta`` as the goal polytope (:mod:`~planner_scp.core.polytopes`)
           and the vector part of ``q_goal^* (x) q_N`` (linear in q_N) in the cube inscribed in
           ``||vec|| <= sin(tol/2)``, which bounds ``angle(q_N, q_goal) <= tol`` (no 4-component
           quaternion equality, which linearisation can make infeasible);
* norms    ``||v||, ||w||, ||F||, ||M||``: the per-axis box plus the tangent plane of the norm ball
           at the reference, an outer polytope that is exact at convergence;
* trust    ``|x_k - xr_k|_inf <= Delta + s_tr_k`` (penalised trust region, paper's olive term);
* keep-out ``sd(r_ref) + n . (r - r_ref) + KEEPOUT_SCALE s_obs >= d_safe`` (penalised, paper's
           purple term, slack in units of KEEPOUT_SCALE = 0.1 m);
* slacks   ``s >= 0``.

Cost ``sum_k u_k^T R u_k dt / (F_max^2 T) + omega (sum s_tr + sum s_obs)``. :func:`constant_values`
writes what stays fixed for a plan; :func:`write_linearization` what a new reference changes and
:func:`write_weights` what a rejected step changes (trust-region bounds and the penalty).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from planner_scp.core.dynamics import AD_PATTERN, BD_PATTERN, NX, R, V, W
from planner_scp.core.polytopes import BALL_DIRECTIONS, BALL_INSCRIBED, NORM_DIRECTIONS
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import conjugate, left_matrix
from planner_scp.core.scaling import Scaling
from planner_scp.scp.linearization import Linearization
from planner_scp.scp.qp.layout import (
    NORM_ROWS,
    PLANAR_FIXED_CONTROLS,
    PLANAR_FIXED_STATES,
    QPLayout,
)

INF = 1e30
#: unit of the keep-out slack: the penalty is omega per KEEPOUT_SCALE metres of violation per knot,
#: so that omega_0 already makes the exact penalty exact for clearances of centimetres
KEEPOUT_SCALE = 0.1


@dataclass(eq=False)
class QPValues:
    """One plan's values: COO entries of ``A`` (``vals``), bounds, cost, and the goal polytope
    ``goal_center + goal_radius * {p : BALL_DIRECTIONS p <= 1}`` in scaled coordinates."""

    vals: np.ndarray
    l: np.ndarray
    u: np.ndarray
    P: sp.csc_matrix
    q: np.ndarray
    cost_scale: float  # cost units: a knot at full force costs 1
    goal_center: np.ndarray
    goal_radius: float


def constant_values(problem: PlanProblem, layout: QPLayout, sc: Scaling) -> QPValues:
    """Everything that stays fixed during a plan; the linearisation's rows are left at zero / +-INF."""
    pb, N = problem, layout.N
    lim, env = pb.limits, pb.environment
    blocks, row_blocks = layout.blocks, layout.row_blocks
    vals = np.zeros(layout.nnz)
    lo_all = np.full(layout.n_rows, -INF)
    hi_all = np.full(layout.n_rows, INF)
    vals[blocks["bounds"]] = 1.0
    vals[blocks["dyn_next"]] = 1.0
    vals[blocks["slack"]] = 1.0
    if layout.trust_rows:  # trust region coefficients: +1 on x, -1/+1 on the slack
        n_tr = NX * N
        tr = vals[blocks["trust"]]
        tr[:n_tr] = 1.0
        tr[n_tr:2 * n_tr] = -1.0
        tr[2 * n_tr:] = 1.0
        vals[blocks["trust"]] = tr
    # terminal attitude: |vec(q_goal^* (x) q_N)|_inf <= sin(tol/2)/sqrt(3), the inscribed cube (rotation
    # costs are tiny, so the cube's conservatism costs nothing measurable and keeps OSQP fast)
    Lg = left_matrix(conjugate(pb.goal.orientation))[:3]
    vals[blocks["att"]] = Lg.ravel()
    ra = row_blocks["att"]
    s_att = np.sin(pb.goal_attitude_tolerance / 2) / np.sqrt(3.0)
    lo_all[ra], hi_all[ra] = -s_att, s_att
    # terminal position: d_i . (r_N - r_goal) <= delta cos(cover), in scaled r = off + L r~
    vals[blocks["goal_ball"]] = BALL_DIRECTIONS.ravel()
    rb_ = row_blocks["goal_ball"]
    lo_all[rb_] = -INF
    goal_center = (pb.goal.position - sc.x_offset[R]) / sc.length
    goal_radius = pb.goal_position_tolerance * BALL_INSCRIBED / sc.length
    hi_all[rb_] = (pb.goal_position_tolerance * BALL_INSCRIBED
                   + BALL_DIRECTIONS @ (pb.goal.position - sc.x_offset[R])) / sc.length
    # fixed norm directions; tangent rows start as the first axis (redundant) until linearised
    dirs = np.vstack([NORM_DIRECTIONS, [1.0, 0.0, 0.0]])
    for name, limit, scale in (("norm_v", lim.v_max, sc.x_scale[3]), ("norm_w", lim.w_max, sc.x_scale[10]),
                               ("norm_f", lim.f_max, sc.u_scale[0]), ("norm_m", lim.m_max, sc.u_scale[3])):
        blk = vals[blocks[name]].reshape(-1, NORM_ROWS, 3)
        blk[:] = dirs
        vals[blocks[name]] = blk.ravel()
        rows = row_blocks[name]
        b = limit / scale
        lo = np.full((blk.shape[0], NORM_ROWS), -b)
        lo[:, -1] = -INF
        lo_all[rows] = lo.ravel()
        hi_all[rows] = b
    slack_rows = layout.slack_rows
    lo_all[slack_rows], hi_all[slack_rows] = 0.0, INF
    # variable bounds (physical, then scaled), written into the rows of the variables that have one.
    # No box on the quaternion: |q| = 1 is the dynamics', and a [-1, 1] box lets the linearised
    # kinematics of a large rotation press a component onto it over a long arc (a degenerate
    # active set that ADMM and the Newton start both struggle with).
    xlo = np.full((N + 1, NX), -np.inf)
    xhi = np.full((N + 1, NX), np.inf)
    xlo[1:, R], xhi[1:, R] = pb.position_bounds
    xlo[N, V], xhi[N, V] = 0.0, 0.0
    xlo[N, W], xhi[N, W] = 0.0, 0.0
    ulo = np.full((N, 6), -np.inf)
    uhi = np.full((N, 6), np.inf)
    if env.planar:
        fixed = np.zeros(NX)
        fixed[2] = env.plane_z
        xlo[1:, PLANAR_FIXED_STATES] = fixed[list(PLANAR_FIXED_STATES)]
        xhi[1:, PLANAR_FIXED_STATES] = fixed[list(PLANAR_FIXED_STATES)]
        ulo[:, PLANAR_FIXED_CONTROLS] = 0.0
        uhi[:, PLANAR_FIXED_CONTROLS] = 0.0
    x0 = pb.start.as_vector()
    xlo[0], xhi[0] = x0, x0
    with np.errstate(invalid="ignore"):
        xlo_s, xhi_s = sc.scale_x(xlo), sc.scale_x(xhi)
    rb = row_blocks["bounds"]
    lo = np.concatenate([xlo_s.ravel(), (ulo / sc.u_scale).ravel()])[layout.bound_vars]
    hi = np.concatenate([xhi_s.ravel(), (uhi / sc.u_scale).ravel()])[layout.bound_vars]
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise AssertionError("a bound row without a finite bound")  # bounded_variables and this disagree
    lo_all[rb] = lo
    hi_all[rb] = hi
    # cost: 1/2 z^T P z with P = 2 R S_u^2 dt / (F_max^2 T), R = I
    diag = np.zeros(layout.nz)
    j_scale = lim.f_max ** 2 * pb.dt  # a knot at full force costs 1
    diag[layout.off_u:layout.off_tr] = np.tile(2.0 * sc.u_scale ** 2 * pb.dt / j_scale, N)
    return QPValues(vals=vals, l=lo_all, u=hi_all, P=sp.diags(diag, format="csc"), q=np.zeros(layout.nz),
                    cost_scale=j_scale, goal_center=goal_center, goal_radius=goal_radius)


def write_linearization(values: QPValues, problem: PlanProblem, layout: QPLayout, sc: Scaling,
                        lin: Linearization, trust_region: float, penalty: float) -> None:
    """Rewrite in place what depends on the reference: dynamics, norm tangents, trust region, keep-outs, penalty."""
    N, blocks, row_blocks = layout.N, layout.blocks, layout.row_blocks
    vals, lo_all, hi_all = values.vals, values.l, values.u
    xs, us = sc.x_scale, sc.u_scale
    # dynamics in scaled variables: xs_{k+1} - S^-1 Ad S xs_k - S^-1 Bd Su us_k = S^-1 (c + Ad off - off)
    ar, ac = AD_PATTERN
    br, bc = BD_PATTERN
    vals[blocks["dyn_A"]] = -(lin.Ad[:, ar, ac] * xs[ac] / xs[ar]).ravel()
    vals[blocks["dyn_B"]] = -(lin.Bd[:, br, bc] * us[bc] / xs[br]).ravel()
    c = lin.psi - np.einsum("kij,kj->ki", lin.Ad, lin.x_ref[:-1]) - np.einsum("kij,kj->ki", lin.Bd, lin.u_ref)
    off = sc.x_offset
    rhs = (c + lin.Ad @ off - off) / xs
    rd = row_blocks["dyn"]
    lo_all[rd] = rhs.ravel()
    hi_all[rd] = rhs.ravel()
    # tangent planes of the norm polytopes at the reference; a tangent along an axis (or at a zero
    # reference) repeats the cube's row there, and is switched off rather than held twice
    for name, ref, limit, scale in (("norm_v", lin.x_ref[1:, V], problem.limits.v_max, xs[3]),
                                    ("norm_w", lin.x_ref[1:, W], problem.limits.w_max, xs[10]),
                                    ("norm_f", lin.u_ref[:, 0:3], problem.limits.f_max, us[0]),
                                    ("norm_m", lin.u_ref[:, 3:6], problem.limits.m_max, us[3])):
        norm = np.linalg.norm(ref, axis=1, keepdims=True)
        tangent = np.where(norm > 1e-9, ref / np.maximum(norm, 1e-300), np.array([1.0, 0.0, 0.0]))
        blk = vals[blocks[name]].reshape(-1, NORM_ROWS, 3)
        blk[:, -1, :] = tangent
        vals[blocks[name]] = blk.ravel()
        tangent_rows = np.arange(row_blocks[name].start, row_blocks[name].stop).reshape(-1, NORM_ROWS)[:, -1]
        repeats_axis = np.max(np.abs(tangent), axis=1) > 1.0 - 1e-9
        hi_all[tangent_rows] = np.where(repeats_axis, INF, limit / scale)
    if layout.trust_rows:  # trust region bounds around the scaled reference
        xr = sc.scale_x(lin.x_ref[1:]).ravel()
        n_tr = NX * N
        rt = row_blocks["trust"]
        lo, hi = lo_all[rt], hi_all[rt]
        hi[:n_tr], lo[:n_tr] = xr + trust_region, -INF
        lo[n_tr:], hi[n_tr:] = xr - trust_region, INF
        lo_all[rt], hi_all[rt] = lo, hi
    # keep-out rows: n . r~ + s~ >= (d_safe - sd + n . (r_ref - off)) / L
    if layout.n_obs:
        n = lin.sd_grad.reshape(-1, 3)
        obs_vals = vals[blocks["obs"]].reshape(-1, 4)
        obs_vals[:, :3] = n
        obs_vals[:, 3] = KEEPOUT_SCALE / sc.length
        vals[blocks["obs"]] = obs_vals.ravel()
        rref = np.repeat(lin.x_ref[1:, R], layout.n_obs, axis=0)
        rhs = (problem.safe_distance - lin.sd.ravel() + np.sum(n * (rref - off[R]), axis=1)) / sc.length
        ro = row_blocks["obs"]
        lo_all[ro], hi_all[ro] = rhs, INF
    # penalty weight on all slacks
    values.q[layout.off_tr:] = penalty


def write_weights(values: QPValues, layout: QPLayout, sc: Scaling, lin: Linearization,
                  trust_region: float, penalty: float) -> None:
    """After a rejection only the trust-region bounds and the penalty change (the reference is kept)."""
    if layout.trust_rows:
        xr = sc.scale_x(lin.x_ref[1:]).ravel()
        n_tr = NX * layout.N
        rt = layout.row_blocks["trust"]
        lo, hi = values.l[rt], values.u[rt]
        hi[:n_tr] = xr + trust_region
        lo[n_tr:] = xr - trust_region
        values.l[rt], values.u[rt] = lo, hi
    values.q[layout.off_tr:] = penalty
