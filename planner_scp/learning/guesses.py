"""The learned initial guesses, registered into :mod:`planner_scp.guesses.registry`.

:func:`register` is the ``planner_scp.guesses`` entry point (setup.py): the registry calls it the first
time a kind it does not know, or ``auto``'s candidate list, is asked for. It adds the kinds ``nn`` (the
paper's MLP) and ``nn_set`` (the obstacle-set model), and the network's guess as a candidate of
``auto`` wherever the out-of-distribution detector (:mod:`planner_scp.learning.runtime.ood`) accepts the
problem's input. Importing this module imports torch.
"""

from __future__ import annotations

from planner_scp.core.problem import PlanProblem
from planner_scp.core.trajectory import Trajectory
from planner_scp.guesses.registry import register_candidate, register_guess
from planner_scp.learning.runtime import ood
from planner_scp.learning.runtime.warm_start import learned_candidate, nn_guess, nn_set_guess


def auto_candidate(problem: PlanProblem) -> Trajectory | None:
    """The network's guess for ``auto``; None where its input is out of distribution or no model loads."""
    detector = ood.default_detector()
    if detector is not None and detector.is_ood(problem):
        return None  # the network was not trained for this input: its guess is not a candidate
    return learned_candidate(problem)


def register() -> None:
    """Register ``nn``, ``nn_set`` and ``auto``'s learned candidate ``nn``."""
    register_guess("nn", nn_guess)
    register_guess("nn_set", nn_set_guess)
    register_candidate("nn", auto_candidate)
