"""OSQP's workspace for one plan: set up once, updated in place, and the wall time spent inside it.

OSQP 1.x: ``setup`` once, then ``update(q=, l=, u=, Ax=)`` with the same sparsity pattern,
``warm_start(x=, y=)``, ``solve(raise_error=False)``. The time of every call is accumulated until
:meth:`OsqpWorkspace.take_time` reports it (with the next solve, or for the plan's set-up).

A start that already meets OSQP's termination test is *confirmed* (:meth:`OsqpWorkspace.solve`
with ``confirm``): OSQP checks termination after every iteration instead of every 25th, for at most
``CONFIRM_ITERATIONS``, so a QP the Newton start solved costs one ADMM iteration, not 25; with
``exact`` (a converged Newton start: already the active-set solution polishing would compute) it
does not polish either. A start it does not confirm goes on under the configured settings from
where ADMM got to.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

#: most ADMM iterations, each checked, of a confirming solve before the configured settings take over
CONFIRM_ITERATIONS = 25


class QPStatus(IntEnum):
    """Outcome of one subproblem solve, mapped from OSQP's status (SOLVED also where a fallback solved it)."""

    SOLVED = 1
    SOLVED_INACCURATE = 2
    MAX_ITERATIONS = 3
    INFEASIBLE = 4
    ERROR = 5


def map_status(status_val: int) -> QPStatus:
    """OSQP's ``info.status_val`` -> :class:`QPStatus`."""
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


@dataclass
class QPSolution:
    """One solved subproblem, unscaled."""

    status: QPStatus
    x: np.ndarray  # physical (N+1, 13)
    u: np.ndarray  # physical (N, 6)
    trust_slack: np.ndarray  # (N,), scaled units
    obstacle_slack: np.ndarray  # (N, n_obs), units of KEEPOUT_SCALE metres
    iterations: int
    osqp_time_s: float  # inside the QP solvers since the previous solve (updates, warm starts, a fallback)
    objective: float
    solver: str = "osqp"  # whose solution this is: "osqp", or the fallback that re-solved a capped QP
    fallback_iterations: int = 0  # the fallback's own iterations (interior-point steps), where it ran


class OsqpWorkspace:
    """The OSQP solver of one plan and the wall time spent in its calls, not yet reported."""

    def __init__(self, P: sp.csc_matrix, q: np.ndarray, A: sp.csc_matrix, l: np.ndarray,
                 u: np.ndarray, settings: dict[str, Any]) -> None:
        self.pending_s = 0.0
        self.max_iter = int(settings.get("max_iter", 4000))  # OSQP's cap (its default where unset)
        #: the settings a confirming solve changes, as configured
        self._configured = {"check_termination": int(settings.get("check_termination", 25)),
                            "polishing": bool(settings.get("polishing", False)), "max_iter": self.max_iter}
        settings = dict(settings)
        rho = settings.pop("rho", None)
        with self.timed():
            self.solver = osqp.OSQP()
            # osqp-python's setup passes rho to OSQP and then sets it once more (a refactorisation):
            # set up with OSQP's default and change it only where it differs
            self.solver.setup(P, q, A, l, u, **settings)
            if rho is not None and rho != self.solver.settings.rho:
                self.solver.update_settings(rho=rho)

    @contextmanager
    def timed(self) -> Iterator[None]:
        """Count the wall time of the block as the QP solver's (OSQP's calls, a fallback solve)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.pending_s += time.perf_counter() - t0

    def update(self, **values: np.ndarray) -> None:
        """New values with the same pattern (``q``, ``l``, ``u``, ``Ax``)."""
        with self.timed():
            self.solver.update(**values)

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        """ADMM's next start: primal ``x``, multipliers ``y``."""
        with self.timed():
            self.solver.warm_start(x=x, y=y)

    def set_tolerance(self, eps_abs: float, eps_rel: float) -> None:
        """Termination tolerances for the next solves (the factorisation is kept)."""
        self.solver.update_settings(eps_abs=eps_abs, eps_rel=eps_rel)

    def solve(self, confirm: bool = False, exact: bool = False) -> tuple[Any, int]:
        """OSQP's result object of one solve and the ADMM iterations it took; ``confirm``: the start
        meets the termination test already, ``exact``: and is the QP's active-set solution (see the
        module docstring)."""
        with self.timed():
            if not confirm:
                res = self.solver.solve(raise_error=False)
                return res, int(res.info.iter)
            self.solver.update_settings(check_termination=1, max_iter=min(CONFIRM_ITERATIONS, self.max_iter),
                                        polishing=self._configured["polishing"] and not exact)
            try:
                res = self.solver.solve(raise_error=False)
            finally:
                self.solver.update_settings(**self._configured)
            used = int(res.info.iter)
            s = osqp.SolverStatus
            if res.info.status_val not in (s.OSQP_MAX_ITER_REACHED, s.OSQP_SOLVED_INACCURATE) or used >= self.max_iter:
                return res, used  # solved, or infeasible, or at the plan's own cap
            self.solver.update_settings(max_iter=self.max_iter - used)  # warm_starting: ADMM goes on from its iterate
            try:
                res = self.solver.solve(raise_error=False)
            finally:
                self.solver.update_settings(max_iter=self.max_iter)
            return res, used + int(res.info.iter)

    def take_time(self) -> float:
        """Wall time inside OSQP since the last call (then reset to zero)."""
        spent, self.pending_s = self.pending_s, 0.0
        return spent
