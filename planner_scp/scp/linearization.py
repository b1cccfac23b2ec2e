"""The subproblem's view of a reference trajectory: the discrete dynamics and keep-out distances
linearised about it (what :mod:`planner_scp.scp.qp` rewrites its values from)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner_scp.core.collision import linearize_keepouts
from planner_scp.core.dynamics import R, discretize
from planner_scp.core.problem import PlanProblem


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


def linearize(problem: PlanProblem, x: np.ndarray, u: np.ndarray) -> Linearization:
    """Discrete map, its Jacobians and the keep-out linearisation at ``(x, u)``."""
    psi, Ad, Bd = discretize(x[:-1], u, problem.dt, problem.robot)
    sd, grad = linearize_keepouts(problem, x[1:, R])
    return Linearization(x_ref=x, u_ref=u, psi=psi, Ad=Ad, Bd=Bd, sd=sd, sd_grad=grad)
