"""Which initial guess a goal's plan starts from: the learned kinds, loaded ahead and falling back to cold.

A broken or missing model must never cost a plan: every failure of a learned guess becomes the cold
guess plus a note for the log and the status message.
"""

from __future__ import annotations

from typing import Any

from planner_scp.core.problem import PlanProblem
from planner_scp.guesses import resolve

_TORCH_CONFIGURED = False


def _limit_torch_threads() -> None:
    """One intra-op thread: sporadic batch-1 inference from a node is much slower with more (docs/benchmarks.md)."""
    global _TORCH_CONFIGURED
    if not _TORCH_CONFIGURED:
        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:
            pass
        _TORCH_CONFIGURED = True


def preload_initial_guess(kind: str, model_path: str = "") -> str:
    """Load torch and the model(s) of ``kind`` now (see :func:`planner_scp.learning.runtime.warm_start.preload`).

    Returns "" or why it failed: a failure costs nothing more than a note, since every plan falls back
    to the cold guess anyway when its learned guess is unavailable (:func:`choose_initial_guess`).
    """
    try:
        from planner_scp.learning.runtime import warm_start

        warm_start.preload(kind, model_path or None)
    except Exception as exc:  # noqa: BLE001 - the plan will say so again and use cold
        return f"{kind} initial guess not loaded ({type(exc).__name__}: {exc}); plans will fall back to cold"
    return ""


def choose_initial_guess(problem: PlanProblem, kind: str, model_path: str = "") -> tuple[Any, str, str]:
    """(initial_guess argument for ``gusto.plan``, kind actually used, note).

    ``cold`` is passed through. For ``nn``/``nn_set``/``auto`` the learned provider is asked here, and any
    failure (module missing, model file unreadable, prediction not finite) falls back to the cold
    guess with the reason in ``note``, so that a broken model never costs a plan.
    """
    if kind == "cold":
        return "cold", "cold", ""
    _limit_torch_threads()
    try:
        provider: Any = kind
        if model_path:
            from planner_scp.learning.runtime import warm_start  # type: ignore[attr-defined]

            factory = getattr(warm_start, "provider", None)
            if factory is None:
                raise ImportError("planner_scp.learning.runtime.warm_start has no provider(kind, model_path)")
            provider = factory(kind, model_path)
        traj, used = resolve.resolve_guess(provider, problem)
        return traj, used, ""
    except Exception as exc:  # noqa: BLE001 - any failure of the learned guess falls back to cold
        return "cold", "cold", f"{kind} initial guess unavailable ({type(exc).__name__}: {exc}); used cold"
