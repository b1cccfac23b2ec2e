"""The units the QP solves in: positions relative to the start over a length scale, velocities
over ``v_max``, rates over ``w_max``, forces over ``F_max``, moments over ``M_max``.

Quantities of order one keep OSQP's relative tolerances and scaling meaningful (ISS coordinates put the
robot near (11, -8, 5) m while moves are a metre or two). The ``auto`` guess scores candidates in the
same units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner_scp.core.dynamics import NU, NX, R
from planner_scp.core.problem import PlanProblem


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
