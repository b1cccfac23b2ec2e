"""GuSTO's convex subproblem (paper eq. 2) as one OSQP problem whose sparsity never changes.

:class:`ConvexSubproblem` ties the rooms of this package together for one plan: the shared layout
(:mod:`~planner_scp.scp.qp.layout`), the plan's values (:mod:`~planner_scp.scp.qp.assembly`), the
OSQP workspace (:mod:`~planner_scp.scp.qp.workspace`) and where ADMM starts each QP
(:mod:`~planner_scp.scp.qp.duals`, :mod:`~planner_scp.scp.qp.newton_start`, chosen by
:mod:`~planner_scp.scp.qp.residual`). The pattern is built once per shape; each SCP iteration rewrites
values in place.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from planner_scp.core.dynamics import NU, NX
from planner_scp.core.problem import PlanProblem
from planner_scp.core.scaling import Scaling
from planner_scp.scp.linearization import Linearization
from planner_scp.scp.qp import duals
from planner_scp.scp.qp.assembly import constant_values, write_linearization, write_weights
from planner_scp.scp.qp.interior_point import InteriorPointSolution, solve_interior_point
from planner_scp.scp.qp.kkt import KeptFactors
from planner_scp.scp.qp.layout import layout_for
from planner_scp.scp.qp.newton_start import NewtonStart, newton_start
from planner_scp.scp.qp.residual import ACCEPTED, Tolerance, kkt_residual
from planner_scp.scp.qp.workspace import CONFIRM_ITERATIONS, OsqpWorkspace, QPSolution, QPStatus, map_status


class _Start(NamedTuple):
    """A candidate start: its kind, primal ``z`` and multipliers ``y`` (scaled), its residual where
    already known, and whether it is a converged Newton start (the QP's active-set solution)."""

    kind: str
    z: np.ndarray
    y: np.ndarray
    residual: float | None = None
    exact: bool = False

    @classmethod
    def newton(cls, kind: str, start: NewtonStart) -> _Start:
        return cls(kind, start.z, start.y, start.residual, start.converged)


class ConvexSubproblem:
    """The QP of one plan: layout shared, values and OSQP workspace built once, values updated per iteration."""

    def __init__(self, problem: PlanProblem, lin: Linearization, trust_region: float, penalty: float,
                 osqp_settings: dict, scale_variables: bool = True, trust_rows: bool = True,
                 fallback: str = "", deadline: float = math.inf):
        self.problem = problem
        self.fallback = fallback  # "clarabel": a QP OSQP leaves at its iteration cap is re-solved (interior_point)
        self.deadline = deadline  # time.perf_counter() by which a fallback solve must end (the plan's limit)
        self.scaling = Scaling.for_problem(problem, scale_variables)
        self.layout = layout_for(problem.num_knots, len(problem.keep_outs), problem.environment.planar, trust_rows)
        self.values = constant_values(problem, self.layout, self.scaling)
        write_linearization(self.values, problem, self.layout, self.scaling, lin, trust_region, penalty)
        v = self.values
        self.workspace = OsqpWorkspace(v.P, v.q, self.matrix(), v.l, v.u, osqp_settings)
        self.tolerance = Tolerance(osqp_settings["eps_abs"], osqp_settings["eps_rel"], osqp_settings["rho"])
        self._last_z: np.ndarray | None = None  # scaled solution of the last solve
        self._last_y: np.ndarray | None = None  # ...and its multipliers
        #: the next solve's start where it meets OSQP's termination test (workspace.solve confirms it)
        self._confirm: _Start | None = None
        #: dual active-set steps of every Newton start computed for this plan (chosen or not), and their time
        self.newton_steps = 0
        self.newton_time_s = 0.0
        self.kept_factors = KeptFactors()  # the Newton starts' factorised row sets, reused from QP to QP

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
    def update(self, lin: Linearization, trust_region: float, penalty: float, estimate_duals: bool = False,
               newton: bool = False) -> str:
        """New reference: rewrite values in place and choose where ADMM restarts; returns the start's kind.

        Candidates, from the last solution ``z`` (scaled): OSQP's own iterate (``"kept"``: the
        previous QP's multipliers, which the new linearisation has made stale), ``z`` with the
        multipliers of *this* QP at it (``"estimate"``, with ``estimate_duals``) and the Newton point
        of this QP from ``z`` and the previous multipliers (``"newton"``, with ``newton``); the one
        with the smallest :func:`~planner_scp.scp.qp.residual.kkt_residual` starts ADMM. The Newton
        point comes first: where OSQP would accept it at once (``residual.ACCEPTED``) the multipliers
        are not re-estimated (a sparse factorisation; OSQP's iterate, which costs nothing to score, is
        still a candidate).
        """
        v = self.values
        write_linearization(v, self.problem, self.layout, self.scaling, lin, trust_region, penalty)
        self.workspace.update(q=v.q, l=v.l, u=v.u, Ax=v.vals[self.layout.perm])
        self._confirm = None
        if self._last_z is None or not (estimate_duals or newton):
            return "kept"
        z, y_last = self._last_z, self._last_y
        a = sp.csr_matrix(self.matrix())
        start = self.newton_start(z, y_last, a) if newton else None
        candidates = [_Start("kept", z, y_last)] if y_last is not None else []
        if estimate_duals and not (start is not None and start.residual <= ACCEPTED):
            candidates.append(_Start("estimate", z, self.estimate_duals(z)))
        if start is not None:
            candidates.append(_Start.newton("newton", start))
        best = self._best(a, candidates)
        if best.kind != "kept":
            self.workspace.warm_start(best.z, best.y)
        return best.kind

    def update_weights(self, trust_region: float, penalty: float, lin: Linearization) -> None:
        """Cheaper update after a rejection: only bounds and costs change (the reference is kept)."""
        v = self.values
        write_weights(v, self.layout, self.scaling, lin, trust_region, penalty)
        self.workspace.update(q=v.q, l=v.l, u=v.u)

    def set_tolerance(self, eps_abs: float, eps_rel: float) -> None:
        """OSQP's termination tolerances for the next solves (the factorisation is kept)."""
        self.workspace.set_tolerance(eps_abs, eps_rel)
        self.tolerance = replace(self.tolerance, eps_abs=eps_abs, eps_rel=eps_rel)

    # ------------------------------------------------------------------ starts
    def warm_start_from(self, x: np.ndarray, u: np.ndarray, estimate_duals: bool = True,
                        equality_start: bool = False) -> str:
        """Warm start the first QP of a plan from a physical trajectory; returns the start's kind.

        ``"guess"``: the trajectory (slacks zero) with the multipliers that make it closest to
        stationary (:meth:`estimate_duals`), or zero ones without ``estimate_duals`` (ADMM then spends
        many iterations rediscovering them even from the exact solution). ``"equality"``: with
        ``equality_start`` (and ``estimate_duals``), the QP's Newton point from the trajectory
        (:meth:`newton_start`), where its :func:`~planner_scp.scp.qp.residual.kkt_residual` is
        smaller than the guess's: a near-solution guess keeps its own point, unless the Newton point is
        one OSQP accepts at once (``residual.ACCEPTED``; the guess's multipliers are then not estimated).
        """
        z = self.variables_from(x, u)
        a = sp.csr_matrix(self.matrix())
        start = self.newton_start(z, a=a) if equality_start and estimate_duals else None
        if start is not None and start.residual <= ACCEPTED:
            self.workspace.warm_start(start.z, start.y)
            self._confirm = _Start.newton("equality", start)
            return "equality"
        y = self.estimate_duals(z) if estimate_duals else np.zeros(self.layout.n_rows)
        candidates = [_Start("guess", z, y)]
        if start is not None:
            candidates.append(_Start.newton("equality", start))
        best = self._best(a, candidates)
        self.workspace.warm_start(best.z, best.y)
        return best.kind

    def start_residual(self, z: np.ndarray, y: np.ndarray, a: sp.spmatrix | None = None) -> float:
        """:func:`~planner_scp.scp.qp.residual.kkt_residual` of ``(z, y)`` for this QP (1: OSQP would stop)."""
        v = self.values
        return kkt_residual(self.matrix() if a is None else a, v.P, v.q, v.l, v.u, z, y, self.tolerance)

    def _best(self, a: sp.spmatrix, candidates: list[_Start]) -> _Start:
        """The candidate start nearest to the QP's KKT conditions (the first one on a tie); the next
        solve confirms it where OSQP would accept it at once."""
        scores = [c.residual if c.residual is not None else self.start_residual(c.z, c.y, a) for c in candidates]
        best = candidates[int(np.argmin(scores))]
        self._confirm = best if min(scores) <= ACCEPTED else None
        return best

    def variables_from(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The QP's (scaled) variable vector of a physical trajectory, slacks zero: the inverse of
        what :meth:`solve` unpacks."""
        lay = self.layout
        z = np.zeros(lay.nz)
        z[: lay.nX] = self.scaling.scale_x(x).ravel()
        z[lay.off_u: lay.off_tr] = (u / self.scaling.u_scale).ravel()
        return z

    def estimate_duals(self, z: np.ndarray) -> np.ndarray:
        """:func:`planner_scp.scp.qp.duals.estimate_duals` for this QP."""
        return duals.estimate_duals(self.layout, self.values, z)

    def newton_start(self, z: np.ndarray, hint: np.ndarray | None = None,
                     a: sp.csr_matrix | None = None) -> NewtonStart | None:
        """:func:`planner_scp.scp.qp.newton_start.newton_start` for this QP (its steps are counted in
        ``newton_steps``; ``a``: the current constraint matrix in CSR, where the caller has it)."""
        t0 = time.perf_counter()
        start = newton_start(self.layout, self.values, z, self.tolerance, hint, kept=self.kept_factors, a=a)
        self.newton_time_s += time.perf_counter() - t0
        if start is not None:
            self.newton_steps += start.steps
        return start

    # ------------------------------------------------------------------ solve
    def solve(self) -> QPSolution:
        """Solve the current QP (OSQP warm-starts from its last iterate or the given start). With a
        ``fallback``, a QP OSQP leaves at its iteration cap (unsolved, or solved only inaccurately) gets
        the interior-point solution instead of ADMM's last iterate (its time counts as the QP's; OSQP's
        iterations are still the count)."""
        start, self._confirm = self._confirm, None
        exact = start is not None and start.exact
        res, used = self.workspace.solve(confirm=start is not None, exact=exact)
        info = res.info
        status = map_status(info.status_val)
        z, y, objective, solver, fallback_iterations = res.x, res.y, float(info.obj_val), "osqp", 0
        if exact and status == QPStatus.SOLVED and used <= CONFIRM_ITERATIONS:
            # OSQP confirmed a converged Newton start: it is the solution polishing would have found
            z, y = start.z, start.y
            objective = float(0.5 * z @ (self.values.P @ z) + self.values.q @ z)
        if self.fallback and used >= self.workspace.max_iter and status in (QPStatus.MAX_ITERATIONS,
                                                                             QPStatus.SOLVED_INACCURATE):
            ip = self._interior_point()
            fallback_iterations = ip.iterations
            if ip.solved:
                z, y, objective, status, solver = ip.z, ip.y, ip.objective, QPStatus.SOLVED, self.fallback
        osqp_time = self.workspace.take_time()
        lay = self.layout
        self._last_z = self._last_y = None
        if y is not None and np.all(np.isfinite(y)):
            self._last_y = np.array(y)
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
                          obstacle_slack=z[lay.off_ob:].reshape(N, lay.n_obs), iterations=used,
                          osqp_time_s=osqp_time, objective=objective, solver=solver,
                          fallback_iterations=fallback_iterations)

    def _interior_point(self) -> InteriorPointSolution:
        """The current QP solved by the fallback; OSQP is warm-started at its solution, so that a QP
        that keeps OSQP's iterate (``"kept"``) starts from it."""
        v = self.values
        with self.workspace.timed():
            ip = solve_interior_point(v.P, v.q, self.matrix(), v.l, v.u, self.deadline - time.perf_counter())
        if ip.solved:
            self.workspace.warm_start(ip.z, ip.y)
        return ip
