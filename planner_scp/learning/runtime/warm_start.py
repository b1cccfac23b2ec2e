"""The learned initial guess ``nn``: predict cubic coefficients, replay them on the plan's own grid.

Steps (paper Algorithm 2, online part), for any N and horizon T:

1. encode the problem (the model's ``encode``: :func:`planner_scp.learning.runtime.features.encode` for the
   MLP, :func:`planner_scp.learning.runtime.set_model.encode_set` for the obstacle-set model) and run it;
2. evaluate the 19 cubics at the plan's knots (states) and interval midpoints (controls);
3. undo the target units (:mod:`planner_scp.learning.runtime.targets`) with *this* problem's T, mass,
   inertia and start position, so a longer horizon gives a slower replay of the same path;
4. hand it to the solver: like every guess it then goes through the guess path
   (:mod:`planner_scp.guesses.consistency`), which moves it as little as possible onto the discrete
   dynamics from the start state, ending in the goal set at rest (a blend of the endpoint errors
   would move positions without velocities, and the guess would disagree with the dynamics).

The shipped model (``planner_scp/models/default.pt`` + ``.json``) is loaded on first use and
cached; ``PLANNER_SCP_WARM_START_MODEL`` names another prefix. Any model file may be either
architecture (the paper's MLP or the obstacle-set model of :mod:`planner_scp.learning.runtime.set_model`;
:func:`planner_scp.learning.runtime.loader.load_model` dispatches on the sidecar), and each encodes the
problem its own way (``model.encode``); the replay below is shared. A second kind, ``nn_set``,
uses the shipped obstacle-set model (``planner_scp/models/obstacle_set``; override with
``PLANNER_SCP_SET_MODEL`` or a ``model_path``), which sees every obstacle instead of the one
nearest the start-goal line. Inference runs on one torch
thread (``torch.set_num_threads(1)`` on first use): batch-1 MLP calls are much slower with a
multi-thread pool in a process that also runs the solver and ROS executors (docs/benchmarks.md).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from contextvars import ContextVar
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from planner_scp.core.dynamics import NU, Q
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import normalize
from planner_scp.core.trajectory import Trajectory
from planner_scp.files.resources import models_dir
from planner_scp.learning.runtime import polyfit
from planner_scp.learning.runtime.loader import load_model
from planner_scp.learning.runtime.model import WarmStartModel
from planner_scp.learning.runtime.targets import from_normalised

if TYPE_CHECKING:
    from planner_scp.learning.runtime.set_model import SetWarmStartModel

MODEL_ENV = "PLANNER_SCP_WARM_START_MODEL"
SET_MODEL_ENV = "PLANNER_SCP_SET_MODEL"
#: learned initial-guess kinds this module registers
LEARNED_KINDS = ("nn", "nn_set")
_ACTIVE_MODEL: ContextVar[str | None] = ContextVar("planner_scp_warm_start_model", default=None)
_CACHE: dict[str, WarmStartModel | SetWarmStartModel] = {}
_LOCK = threading.Lock()
_threads_set = False


def default_model_path() -> Path:
    """Prefix of the model ``nn`` uses: ``$PLANNER_SCP_WARM_START_MODEL`` or the shipped default."""
    return Path(os.environ.get(MODEL_ENV) or models_dir() / "default")


def default_set_model_path() -> Path:
    """Prefix of the model ``nn_set`` uses: ``$PLANNER_SCP_SET_MODEL`` or the shipped obstacle-set model."""
    return Path(os.environ.get(SET_MODEL_ENV) or models_dir() / "obstacle_set")


def model_path_for(kind: str, model_path: str | Path | None = None) -> Path:
    """The model initial guess ``kind`` uses: ``model_path`` if given, else its shipped one (nn_set: the set model)."""
    if model_path:
        return Path(model_path)
    return default_set_model_path() if kind == "nn_set" else default_model_path()


def _single_thread() -> None:
    global _threads_set
    if not _threads_set:
        import torch

        torch.set_num_threads(1)
        _threads_set = True


def load_cached(path: str | Path | None = None) -> WarmStartModel | SetWarmStartModel:
    """The model at ``path`` (default: :func:`default_model_path`), either architecture, loaded once per process."""
    key = str(Path(path) if path is not None else default_model_path())
    model = _CACHE.get(key)
    if model is None:
        with _LOCK:
            model = _CACHE.get(key)
            if model is None:
                _single_thread()
                model = load_model(key)
                _CACHE[key] = model
    return model


def preload(kind: str, model_path: str | Path | None = None) -> None:
    """Load now what initial guess ``kind`` will use (torch, its model; for ``auto`` the OOD detector too).

    For a node at start-up: importing torch alone takes seconds, and many more inside a busy
    process, which the first plan must not pay against its deadline. Raises what loading raises.
    """
    if kind == "cold":
        return
    if kind not in (*LEARNED_KINDS, "auto"):
        raise ValueError(f"unknown initial guess kind {kind!r} (known: cold, nn, nn_set, auto)")
    load_cached(model_path_for(kind, model_path))
    if kind == "auto":
        from planner_scp.learning.runtime.ood import default_detector

        default_detector()


def trajectory_from_coefficients(problem: PlanProblem, coeffs: np.ndarray, start_sign: float) -> Trajectory:
    """Steps 2-3 of the module docstring: coefficients (76,) in target units -> the predicted trajectory
    on the plan's grid, as predicted (the guess path of :mod:`planner_scp.guesses.consistency` then makes
    it agree with the dynamics and end in the goal set, as for every guess)."""
    n = problem.num_knots
    xn, un = polyfit.evaluate(coeffs, n)
    robot = problem.robot
    x, u = from_normalised(xn, un, problem.start.position, start_sign, problem.horizon_s, robot.mass, robot.inertia)
    x[0] = problem.start.as_vector()
    x[:, Q] = normalize(x[:, Q])
    return Trajectory(t=problem.times, x=x, u=u.reshape(n, NU))


def predict(problem: PlanProblem, model: WarmStartModel | SetWarmStartModel | None = None) -> Trajectory:
    """The network's guess for ``problem`` (the shipped model unless ``model`` is given; either architecture)."""
    model = model or load_cached()
    features, sign = model.encode(problem)
    coeffs = model.predict(features)
    return trajectory_from_coefficients(problem, coeffs, sign)


def nn_guess(problem: PlanProblem) -> Trajectory:
    """Initial-guess provider ``nn`` (registered by :mod:`planner_scp.learning.guesses`)."""
    return predict(problem)


def nn_set_guess(problem: PlanProblem) -> Trajectory:
    """Initial-guess provider ``nn_set``: the shipped obstacle-set model (every obstacle is an input)."""
    return predict(problem, load_cached(default_set_model_path()))


def provider_for(path: str | Path, name: str = "nn") -> Callable[[PlanProblem], Trajectory]:
    """A provider that uses the model at ``path`` (either architecture), reported as kind ``name``."""
    def nn_custom(problem: PlanProblem) -> Trajectory:
        return predict(problem, load_cached(path))

    nn_custom.__name__ = name
    return nn_custom


def learned_candidate(problem: PlanProblem, model_path: str | Path | None = None) -> Trajectory | None:
    """The network's guess as one candidate of ``auto`` (:mod:`planner_scp.guesses.auto`).

    ``None`` when no model can be loaded or the prediction is not finite, so ``auto`` simply
    goes on without it. The model is ``model_path``, else the one :func:`provider` made active
    for this call, else the default. (Whether the input is out of distribution is for the caller
    to judge; the sidecar's ``input_range`` holds the training inputs' per-feature range.)
    """
    path = model_path if model_path is not None else _ACTIVE_MODEL.get()
    try:
        model = load_cached(path)
    except (OSError, ValueError, KeyError, RuntimeError):
        return None
    traj = predict(problem, model)
    return traj if traj.is_finite() else None


def provider(kind: str, model_path: str | Path | None = None) -> Callable[[PlanProblem], object]:
    """Provider for ``kind`` (``nn``, ``nn_set`` or ``auto``) using the model at ``model_path`` (the node's parameter).

    With a ``model_path``, ``nn`` and ``nn_set`` both use that file (whichever architecture it
    holds); without, each its shipped model.
    """
    if kind in LEARNED_KINDS:
        if model_path:
            return provider_for(model_path, kind)
        return nn_guess if kind == "nn" else nn_set_guess
    if kind == "auto":
        def auto_with_model(problem: PlanProblem):
            from planner_scp.guesses.auto import auto_guess

            token = _ACTIVE_MODEL.set(str(model_path) if model_path else None)
            try:
                return auto_guess(problem)
            finally:
                _ACTIVE_MODEL.reset(token)

        auto_with_model.__name__ = "auto"
        return auto_with_model
    raise ValueError(f"no learned provider for initial guess kind {kind!r} (known: nn, nn_set, auto)")

