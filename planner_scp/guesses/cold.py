"""The ``cold`` guess: Astrobee's flight initialisation."""

from __future__ import annotations

import numpy as np

from planner_scp.core.dynamics import NU, NX, Q, R
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import slerp
from planner_scp.core.trajectory import Trajectory


def cold_guess(problem: PlanProblem) -> Trajectory:
    """Straight line, slerped attitude, zero velocity, rate and controls."""
    t = problem.times
    s = t / problem.horizon_s
    x = np.zeros((t.size, NX))
    x[:, R] = problem.start.position + s[:, None] * (problem.goal.position - problem.start.position)
    x[:, Q] = slerp(problem.start.orientation, problem.goal.orientation, s)
    x[0] = problem.start.as_vector()
    return Trajectory(t=t, x=x, u=np.zeros((problem.num_knots, NU)))
