"""GuSTO's convex subproblem (paper eq. 2) as one OSQP problem whose sparsity never changes.

:class:`ConvexSubproblem` ties the rooms of this package together for one plan: the shared layout
(:mod:`~planner_scp.scp.qp.layout`), the plan's values (:mod:`~planner_scp.scp.qp.assembly`), the
OSQP workspace (:mod:`~planner_scp.scp.qp.workspace`) and the first QP's start
(:mod:`~planner_scp.scp.qp.duals`, :mod:`~planner_scp.scp.qp.equality_start`). The pattern is built
once per (N, obstacle count); each SCP iteration rewrites values in place.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from planner_scp.core.dynamics import NU, NX
from planner_scp.core.problem import PlanProblem
from planner_scp.core.scaling import Scaling
from planner_scp.scp.linearization import Linearization
from planner_scp.scp.qp import duals, equality_start
from planner_scp.scp.qp.assembly import constant_values, write_linearization, write_weights
from planner_scp.scp.qp.layout import layout_for
from planner_scp.scp.qp.workspace import OsqpWorkspace, QPSolution, QPStatus, map_status


class ConvexSubproblem:
    """The QP of one plan: layout shared, values and OSQP workspace built once, values updated per iteration."""

    def __init__(self, problem: PlanProblem, lin: Linearization, trust_region: float, penalty: float,
                 osqp_settings: dict, scale_variables: bool = True):
        self.problem = problem
        self.scaling = Scaling.for_problem(problem, scale_variables)
        self.layout = layout_for(problem.num_knots, len(problem.keep_outs))
        self.values = constant_values(problem, self.layout, self.scaling)
        write_linearization(self.values, problem, self.layout, self.scaling, lin, trust_region, penalty)
        v = self.values
        self.workspace = OsqpWorkspace(v.P, v.q, self.matrix(), v.l, v.u, osqp_settings)
        self._last_z: np.ndarray | None = None  # scaled solution of the last solve

    @property
    def cost_scale(self) -> float:
        """The cost's unit: a knot at full force costs 1."""
        return self.values.cost_scale

    def matrix(self) -> sp.csc_matrix:
        """The current constraint matrix ``A``."""
        return self.layout.matrix(self.values.vals)

    def take_osqp_time(self) -> float:
        """Wall time inside OSQP not yet reported with a solve (set-up, warm start), then reset."""
        return self.workspace.take_time()

    # ------------------------------------------------------------------ updates
    def update(self, lin: Linearization, trust_region: float, penalty: float, estimate_duals: bool = False) -> None:
        """New reference: rewrite values in place. ``estimate_duals``: restart OSQP from the last
        solution with the multipliers of *this* QP at it (:meth:`estimate_duals`) instead of the
        previous QP's, which the new linearisation has made stale."""
        v = self.values
        write_linearization(v, self.problem, self.layout, self.scaling, lin, trust_region, penalty)
        self.workspace.update(q=v.q, l=v.l, u=v.u, Ax=v.vals[self.layout.perm])
        if estimate_duals and self._last_z is not None:
            self.workspace.warm_start(self._last_z, self.estimate_duals(self._last_z))

    def update_weights(self, trust_region: float, penalty: float, lin: Linearization) -> None:
        """Cheaper update after a rejection: only bounds and costs change (the reference is kept)."""
        v = self.values
        write_weights(v, self.layout, self.scaling, lin, trust_region, penalty)
        self.workspace.update(q=v.q, l=v.l, u=v.u)

    def set_tolerance(self, eps_abs: float, eps_rel: float) -> None:
        """OSQP's termination tolerances for the next solves (the factorisation is kept)."""
        self.workspace.set_tolerance(eps_abs, eps_rel)

    # ------------------------------------------------------------------ the first QP's start
    def warm_start_from(self, x: np.ndarray, u: np.ndarray, estimate_duals: bool = True,
                        equality_start: bool = False) -> bool:
        """Warm start the first QP of a plan from a physical trajectory; True if the equality start was used.

        The primal part is the trajectory (slacks zero). The dual part is :meth:`estimate_duals` of
        it, or zero (ADMM then spends many iterations rediscovering the multipliers even from the
        exact solution). With ``equality_start`` (and ``estimate_duals``) ADMM starts from
        :meth:`equality_start` of the trajectory instead, where that system is regular and the Newton
        point is no farther from the QP's feasible set than the trajectory (:meth:`primal_residual`);
        a near-solution guess keeps its own point.
        """
        z = self.variables_from(x, u)
        start = self.equality_start(z) if (equality_start and estimate_duals) else None
        if start is not None:
            a = self.matrix()
            if self.primal_residual(start[0], a) > self.primal_residual(z, a):
                start = None  # a guess already nearer the QP's feasible set (a near-solution) keeps its point
        if start is not None:
            z, y = start
        else:
            y = self.estimate_duals(z) if estimate_duals else np.zeros(self.layout.n_rows)
        self.workspace.warm_start(z, y)
        return start is not None

    def variables_from(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The QP's (scaled) variable vector of a physical trajectory, slacks zero: the inverse of
        what :meth:`solve` unpacks."""
        lay = self.layout
        z = np.zeros(lay.nz)
        z[: lay.nX] = self.scaling.scale_x(x).ravel()
        z[lay.off_u: lay.off_tr] = (u / self.scaling.u_scale).ravel()
        return z

    def primal_residual(self, z: np.ndarray, a: sp.spmatrix | None = None) -> float:
        """OSQP's primal residual at ``z``: the largest distance of a row ``A z`` outside ``[l, u]``
        (``a``: the current constraint matrix, when the caller has it already)."""
        az = (self.matrix() if a is None else a) @ z
        return float(np.max(np.maximum(az - self.values.u, 0.0) + np.maximum(self.values.l - az, 0.0)))

    def estimate_duals(self, z: np.ndarray) -> np.ndarray:
        """:func:`planner_scp.scp.qp.duals.estimate_duals` for this QP."""
        return duals.estimate_duals(self.layout, self.values, z)

    def equality_start(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """:func:`planner_scp.scp.qp.equality_start.equality_start` for this QP."""
        return equality_start.equality_start(self.layout, self.values, z)

    # ------------------------------------------------------------------ solve
    def solve(self) -> QPSolution:
        """Solve the current QP (OSQP warm-starts from its last iterate or the given start)."""
        res = self.workspace.solve()
        info = res.info
        status = map_status(info.status_val)
        osqp_time = self.workspace.take_time()
        lay = self.layout
        z = res.x
        self._last_z = None
        if z is None or not np.all(np.isfinite(z)):
            z = np.full(lay.nz, np.nan)
            if status in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE):
                status = QPStatus.ERROR
        else:
            self._last_z = np.array(z)
        N, sc = lay.N, self.scaling
        x = sc.unscale_x(z[: lay.nX].reshape(N + 1, NX))
        u = z[lay.off_u: lay.off_tr].reshape(N, NU) * sc.u_scale
        return QPSolution(status=status, x=x, u=u, trust_slack=z[lay.off_tr: lay.off_ob],
                          obstacle_slack=z[lay.off_ob:].reshape(N, lay.n_obs), iterations=int(info.iter),
                          osqp_time_s=osqp_time, objective=float(info.obj_val))
