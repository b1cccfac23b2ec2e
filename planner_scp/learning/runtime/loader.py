"""Load any warm-start model file, whichever architecture its sidecar names."""

from __future__ import annotations

from pathlib import Path

from planner_scp.learning.runtime.model import WarmStartModel
from planner_scp.learning.runtime.model_files import read_model_files
from planner_scp.learning.runtime.set_model import ARCHITECTURE, SetWarmStartModel


def load_model(path: str | Path, check_hash: bool = True) -> WarmStartModel | SetWarmStartModel:
    """Load any warm-start model file, dispatching on the sidecar's ``architecture.class``.

    ``WarmStartMLP``: the paper's MLP (:meth:`WarmStartModel.load`); ``ObstacleSetNet``: the
    obstacle-set model (:mod:`planner_scp.learning.runtime.set_model`). Both expose ``encode(problem)``,
    ``predict(inputs)`` and ``prior_of(inputs)``, so the warm start uses either unchanged.
    """
    meta, pt, js = read_model_files(path, check_hash)
    cls = meta.get("architecture", {}).get("class", "WarmStartMLP")
    if cls == "WarmStartMLP":
        return WarmStartModel.from_files(meta, pt)
    if cls != ARCHITECTURE:
        raise ValueError(f"{js}: unknown architecture class {cls!r} (known: WarmStartMLP, {ARCHITECTURE})")
    return SetWarmStartModel.from_files(meta, pt)
