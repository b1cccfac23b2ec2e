"""The learned initial guess ``nn``: predict cubic coefficients, replay them on the plan's own grid.

Steps (paper Algorithm 2, online part), for any N and horizon T:

1. encode the problem (the model's ``encode``: :func:`planner_scp.learning.runtime.features.encode` for the
   MLP, :func:`planner_scp.learning.runtime.set_model.encode_set` for the obstacle-set model) and run it;
2. evaluate the 19 cubics at the plan's knots (states) and interval midpoints (controls);
3. undo the target units (:mod:`planner_scp.learning.runtime.targets`) with *this* problem's T, mass,
   inertia and start position, so a longer horizon gives a slower replay of the same path;
4. fix the endpoints: add the linear blend ``(1 - tau) e0 + tau e1`` of the endpoint errors so
   the guess starts exactly at the start state and ends at the goal pose with zero velocity and
   rate (the goal quaternion sign nearest the prediction), renormalise every quaternion;
5. planar environments: zero the out-of-plane components; clip speeds, rates, forces and
   moments to the limits (the QP's bounds), so the first QP's warm start is inside its box.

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

from planner_scp.core.dynamics import NU, NX, Q, R, V, W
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


def fix_endpoints(x: np.ndarray, x_start: np.ndarray, x_goal: np.ndarray) -> np.ndarray:
    """Blend the endpoint errors away linearly in tau and renormalise quaternions (vectorised).

    ``x`` (..., N+1, 13); ``x_start``/``x_goal`` (..., 13). The goal quaternion takes the sign
    nearest the prediction's last knot (q and -q are one attitude; the QP's terminal constraint
    accepts both), and the prediction follows the sign of the start quaternion.
    """
    x = np.array(x, dtype=float)
    x0, x1 = np.array(x_start, dtype=float), np.array(x_goal, dtype=float)
    flip0 = np.sum(x[..., 0, Q] * x0[..., Q], axis=-1) < 0
    x[..., Q] *= np.where(flip0, -1.0, 1.0)[..., None, None]
    flip1 = np.sum(x[..., -1, Q] * x1[..., Q], axis=-1) < 0
    x1[..., Q] *= np.where(flip1, -1.0, 1.0)[..., None]
    tau = np.linspace(0.0, 1.0, x.shape[-2])[:, None]
    x = x + (1.0 - tau) * (x0 - x[..., 0, :])[..., None, :] + tau * (x1 - x[..., -1, :])[..., None, :]
    x[..., Q] = normalize(x[..., Q])
    return x


def trajectory_from_coefficients(problem: PlanProblem, coeffs: np.ndarray, start_sign: float) -> Trajectory:
    """Steps 2-5 of the module docstring: coefficients (76,) in target units -> a guess on the plan's grid."""
    n = problem.num_knots
    xn, un = polyfit.evaluate(coeffs, n)
    robot = problem.robot
    x, u = from_normalised(xn, un, problem.start.position, start_sign, problem.horizon_s, robot.mass, robot.inertia)
    x0 = problem.start.as_vector()
    x1 = np.zeros(NX)
    x1[R] = problem.goal.position
    x1[Q] = problem.goal.orientation
    x = fix_endpoints(x, x0, x1)
    lim = problem.limits
    if problem.environment.planar:
        x[1:, 2] = problem.environment.plane_z
        x[1:, [5, 6, 7, 10, 11]] = 0.0
        x[1:, Q] = normalize(x[1:, Q])
        u[:, [2, 3, 4]] = 0.0
    for block, limit, target in ((V, lim.v_max, x[1:]), (W, lim.w_max, x[1:])):
        norm = np.linalg.norm(target[:, block], axis=1, keepdims=True)
        target[:, block] *= np.minimum(1.0, limit / np.maximum(norm, 1e-12))
    for block, limit in ((slice(0, 3), lim.f_max), (slice(3, 6), lim.m_max)):
        norm = np.linalg.norm(u[:, block], axis=1, keepdims=True)
        u[:, block] *= np.minimum(1.0, limit / np.maximum(norm, 1e-12))
    x[0] = x0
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

