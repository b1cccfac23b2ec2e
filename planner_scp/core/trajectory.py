"""A discrete trajectory on a time grid: knots x_0..x_N and zero-order-hold controls u_0..u_{N-1}.

Controls convention: ``u_k`` acts on ``[t_k, t_{k+1})``; there is no ``u_N`` (the paper's sum
over t = 0..N would add a control after the last knot that influences nothing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner_scp.core.dynamics import NU, NX


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray  # (N+1,)
    x: np.ndarray  # (N+1, 13)
    u: np.ndarray  # (N, 6)

    def __post_init__(self) -> None:
        n = self.t.shape[0] - 1
        if self.x.shape != (n + 1, NX) or self.u.shape != (n, NU):
            raise ValueError(f"trajectory shapes t {self.t.shape}, x {self.x.shape}, u {self.u.shape} do not match "
                             f"N+1 = {n + 1} knots of 13 states and N = {n} controls of 6")

    @property
    def num_knots(self) -> int:
        """N: the number of intervals."""
        return self.t.shape[0] - 1

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.u)) and np.all(np.isfinite(self.t)))
