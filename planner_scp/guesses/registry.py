"""The registry of initial-guess kinds beyond the built-in ones, and of ``auto``'s extra candidates.

Other rooms add kinds without the guesses importing them: a package declares a function in the
``planner_scp.guesses`` entry-point group (the learning room's ``nn`` and ``nn_set``: see setup.py),
which the registry calls the first time an unknown kind or the candidate list is asked for; that
function calls :func:`register_guess` and :func:`register_candidate`. A plugin that cannot be
imported (e.g. torch is not installed) simply adds nothing.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from importlib.metadata import entry_points

from planner_scp.core.problem import PlanProblem
from planner_scp.core.trajectory import Trajectory

#: the entry-point group of guess plugins: each entry is a function of no arguments that registers
PLUGIN_GROUP = "planner_scp.guesses"

#: A provider returns a trajectory, or (trajectory, kind) when it chose among candidates.
GuessProvider = Callable[[PlanProblem], "Trajectory | tuple[Trajectory, str]"]
#: A candidate source returns a guess for ``auto`` to score, or None when it has none for this problem.
CandidateSource = Callable[[PlanProblem], "Trajectory | None"]

_PROVIDERS: dict[str, GuessProvider] = {}
_CANDIDATES: dict[str, CandidateSource] = {}
_LOCK = threading.Lock()
_plugins_loaded = False


def register_guess(kind: str, provider: GuessProvider) -> None:
    """Make ``kind`` usable as ``plan(..., initial_guess=kind)``."""
    _PROVIDERS[kind] = provider


def register_candidate(kind: str, source: CandidateSource) -> None:
    """Offer ``auto`` a candidate ``kind`` (scored with the built-in ones; reported as ``auto:<kind>``)."""
    _CANDIDATES[kind] = source


def load_plugins() -> None:
    """Call every function of the ``planner_scp.guesses`` entry-point group once per process."""
    global _plugins_loaded
    with _LOCK:
        if _plugins_loaded:
            return
        for ep in entry_points(group=PLUGIN_GROUP):
            try:
                ep.load()()
            except ImportError:
                continue  # an optional dependency is missing: the plugin's kinds stay unavailable
        _plugins_loaded = True


def registered_provider(kind: str) -> GuessProvider | None:
    """The provider of a registered (not built-in) ``kind``, loading the plugins if needed."""
    if kind not in _PROVIDERS:
        load_plugins()
    return _PROVIDERS.get(kind)


def registered_kinds() -> list[str]:
    """The registered kinds (plugins loaded)."""
    load_plugins()
    return sorted(_PROVIDERS)


def candidate_sources() -> list[tuple[str, CandidateSource]]:
    """``auto``'s registered candidate sources, in registration order (plugins loaded)."""
    load_plugins()
    return list(_CANDIDATES.items())
