"""Initial guesses (reference trajectories) for GuSTO's first linearisation.

``cold``: the straight line from start to goal with slerped attitude, zero velocity, zero rate
and zero controls (Astrobee's flight initialisation). ``geometric``: a collision-free path,
time-parametrised (:mod:`planner_scp.geometric`). ``auto``: the best-scoring of the candidates
(:mod:`planner_scp.auto_guess`). The learned warm start ``nn`` registers itself with
:func:`register_guess` from :mod:`planner_scp.learning.warm_start`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner_scp.core.dynamics import NU, NX, Q, R
from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import slerp
from planner_scp.core.trajectory import Trajectory

#: A provider returns a trajectory, or (trajectory, kind) when it chose among candidates.
GuessProvider = Callable[[PlanProblem], "Trajectory | tuple[Trajectory, str]"]
_PROVIDERS: dict[str, GuessProvider] = {}


def register_guess(kind: str, provider: GuessProvider) -> None:
    """Make ``kind`` usable as ``plan(..., initial_guess=kind)``."""
    _PROVIDERS[kind] = provider


def available_guesses() -> list[str]:
    _load_optional_providers()
    return sorted(_PROVIDERS)


def cold_guess(problem: PlanProblem) -> Trajectory:
    """Straight line, slerped attitude, zero velocity, rate and controls."""
    t = problem.times
    s = t / problem.horizon_s
    x = np.zeros((t.size, NX))
    x[:, R] = problem.start.position + s[:, None] * (problem.goal.position - problem.start.position)
    x[:, Q] = slerp(problem.start.orientation, problem.goal.orientation, s)
    x[0] = problem.start.as_vector()
    return Trajectory(t=t, x=x, u=np.zeros((problem.num_knots, NU)))


def _geometric(problem: PlanProblem) -> Trajectory:
    from planner_scp.geometric import geometric_guess

    return geometric_guess(problem)


def _auto(problem: PlanProblem) -> tuple[Trajectory, str]:
    from planner_scp.auto_guess import auto_guess

    return auto_guess(problem)


register_guess("cold", cold_guess)
register_guess("geometric", _geometric)
register_guess("auto", _auto)


def _load_optional_providers() -> None:
    """Learned providers live in planner_scp.learning; import them only when asked for."""
    if "nn" not in _PROVIDERS:
        try:
            import planner_scp.learning.warm_start  # noqa: F401  (registers "nn")
        except ImportError:
            pass


def resolve_guess(initial_guess: str | Trajectory | GuessProvider, problem: PlanProblem) -> tuple[Trajectory, str]:
    """The reference trajectory to start from and the name of its kind."""
    if isinstance(initial_guess, Trajectory):
        traj, kind = initial_guess, "given"
    elif callable(initial_guess):
        traj, kind = initial_guess(problem), getattr(initial_guess, "__name__", "custom")
    else:
        kind = str(initial_guess)
        if kind not in _PROVIDERS:
            _load_optional_providers()
        if kind not in _PROVIDERS:
            raise ProblemError("initial_guess", f"unknown initial guess '{kind}' (known: {', '.join(available_guesses())})")
        traj = _PROVIDERS[kind](problem)
    if isinstance(traj, tuple):
        traj, kind = traj
    if traj.num_knots != problem.num_knots:
        raise ProblemError("initial_guess", f"guess has N = {traj.num_knots} intervals, the problem N = {problem.num_knots}")
    if not traj.is_finite():
        raise ProblemError("initial_guess", "guess contains NaN or infinite values")
    return traj, kind
