"""Initial guesses (reference trajectories) for GuSTO's first linearisation, by kind.

Built in: ``cold`` (:mod:`~planner_scp.guesses.cold`: the straight line from start to goal with
slerped attitude, zero velocity, rate and controls, Astrobee's flight initialisation), ``geometric``
(:mod:`~planner_scp.guesses.geometric`: a collision-free path, time-parametrised) and ``auto``
(:mod:`~planner_scp.guesses.auto`: the best-scoring of the candidates). Further kinds (the learned
``nn`` and ``nn_set``) come from the registry (:mod:`~planner_scp.guesses.registry`). A given
trajectory (e.g. a solution file's) may be on any grid: it is resampled onto the problem's
(:mod:`~planner_scp.guesses.resample`).

Every guess but the cold one then goes through the guess path of
:mod:`~planner_scp.guesses.consistency`: what reaches the solver agrees with the discrete dynamics
and ends in the goal set. The cold guess stays the flight's straight line at rest.
"""

from __future__ import annotations

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import PlanProblem
from planner_scp.core.trajectory import Trajectory
from planner_scp.guesses.auto import auto_guess
from planner_scp.guesses.cold import cold_guess
from planner_scp.guesses.consistency import make_consistent
from planner_scp.guesses.geometric import geometric_guess
from planner_scp.guesses.registry import GuessProvider, registered_kinds, registered_provider
from planner_scp.guesses.resample import resample, same_grid

BUILTIN: dict[str, GuessProvider] = {"cold": cold_guess, "geometric": geometric_guess, "auto": auto_guess}
#: kinds whose guess reaches the solver as it is: the flight's cold start (also when auto picks it)
COLD_KINDS = ("cold", "auto:cold")


def available_guesses() -> list[str]:
    """Every kind ``plan(..., initial_guess=kind)`` accepts here."""
    return sorted(set(BUILTIN) | set(registered_kinds()))


def resolve_guess(initial_guess: str | Trajectory | GuessProvider, problem: PlanProblem) -> tuple[Trajectory, str]:
    """The reference trajectory to start from and the name of its kind."""
    if isinstance(initial_guess, Trajectory):
        traj, kind = initial_guess, "given"
    elif callable(initial_guess):
        traj, kind = initial_guess(problem), getattr(initial_guess, "__name__", "custom")
    else:
        kind = str(initial_guess)
        provider = BUILTIN.get(kind) or registered_provider(kind)
        if provider is None:
            raise ProblemError("initial_guess", f"unknown initial guess '{kind}' (known: {', '.join(available_guesses())})")
        traj = provider(problem)
    if isinstance(traj, tuple):
        traj, kind = traj
    if not traj.is_finite():
        raise ProblemError("initial_guess", "guess contains NaN or infinite values")
    return on_grid(traj, kind, problem), kind


def on_grid(traj: Trajectory, kind: str, problem: PlanProblem) -> Trajectory:
    """A guess of ``kind`` on ``problem``'s grid: resampled where its grid differs and, unless it is the
    cold start, made to agree with the dynamics. Raises ProblemError (field ``initial_guess``) where
    that fails."""
    if not same_grid(traj, problem):
        try:
            traj = resample(traj, problem)
        except ValueError as exc:
            raise ProblemError("initial_guess", str(exc)) from None
    if kind not in COLD_KINDS:
        traj = make_consistent(problem, traj)
        if not traj.is_finite():
            raise ProblemError("initial_guess", "the guess could not be made to agree with the dynamics")
    return traj
