"""Out-of-distribution score of the learned warm start's input, with a calibrated threshold.

Score: the mean distance from a problem's 20 input features (:mod:`planner_scp.learning.runtime.features`)
to its ``k`` nearest training inputs of the same environment, each feature divided by its training
standard deviation in that environment (the ISS and the granite table have scales a factor ten
apart, so one joint scaling would make the table's obstacles invisible).
The threshold is the ``quantile`` of the same score over held-out *validation* inputs (problems
from the training distribution the reference set has not seen), so that by construction about
``1 - quantile`` of in-distribution problems are flagged. ``auto`` drops the network's candidate
when the score passes the threshold: a guess the network was never trained for is not trusted.

File: ``default_ood.npz`` beside the model (per environment: reference points, scales, threshold).
``planner-scp ood-fit DATASET_DIR... -o planner_scp/models/default_ood.npz`` builds it
(:mod:`planner_scp.learning.offline.ood_fit`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner_scp.core.atomic import atomic_open
from planner_scp.core.problem import PlanProblem
from planner_scp.files.resources import models_dir
from planner_scp.learning.runtime.features import encode

DEFAULT_PATH = models_dir() / "default_ood.npz"


@dataclass(frozen=True)
class OODDetector:
    reference: np.ndarray  # (M, 20) scaled training inputs
    mean: np.ndarray  # (20,)
    scale: np.ndarray  # (20,)
    threshold: float
    k: int = 5
    quantile: float = 0.99

    def _scaled(self, features: np.ndarray) -> np.ndarray:
        return (np.atleast_2d(np.asarray(features, float)) - self.mean) / self.scale

    def score(self, features: np.ndarray) -> np.ndarray:
        """Mean distance to the k nearest reference inputs, per row of ``features`` (B, 20)."""
        z = self._scaled(features).astype(np.float32)
        d2 = (np.sum(z * z, axis=1)[:, None] - 2.0 * z @ self.reference.T
              + np.sum(self.reference * self.reference, axis=1)[None, :])
        d = np.sqrt(np.maximum(d2, 0.0))
        k = min(self.k, d.shape[1])
        return np.mean(np.partition(d, k - 1, axis=1)[:, :k], axis=1)

    def problem_score(self, problem: PlanProblem) -> float:
        return float(self.score(encode(problem)[0])[0])

    def is_ood(self, problem: PlanProblem) -> bool:
        return self.problem_score(problem) > self.threshold



@dataclass(frozen=True)
class OODDetectorSet:
    """One detector per environment; problems of an unknown environment are out of distribution."""

    detectors: dict[str, OODDetector]

    def problem_score(self, problem: PlanProblem) -> float:
        det = self.detectors.get(problem.environment.name)
        return np.inf if det is None else det.problem_score(problem)

    def is_ood(self, problem: PlanProblem) -> bool:
        det = self.detectors.get(problem.environment.name)
        return det is None or det.is_ood(problem)

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {}
        for env, d in self.detectors.items():
            arrays.update({f"{env}/reference": d.reference.astype(np.float32), f"{env}/mean": d.mean,
                           f"{env}/scale": d.scale, f"{env}/threshold": np.array(d.threshold),
                           f"{env}/k": np.array(d.k), f"{env}/quantile": np.array(d.quantile)})
        with atomic_open(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    @staticmethod
    def load(path: str | Path) -> OODDetectorSet:
        with np.load(Path(path), allow_pickle=False) as d:
            envs = sorted({k.split("/")[0] for k in d.files})
            return OODDetectorSet({e: OODDetector(reference=d[f"{e}/reference"].astype(np.float32),
                                                  mean=d[f"{e}/mean"], scale=d[f"{e}/scale"],
                                                  threshold=float(d[f"{e}/threshold"]), k=int(d[f"{e}/k"]),
                                                  quantile=float(d[f"{e}/quantile"])) for e in envs})


_CACHE: dict[str, OODDetectorSet | None] = {}


def default_detector(path: str | Path | None = None) -> OODDetectorSet | None:
    """The shipped detector (cached), or None when there is none."""
    key = str(path or DEFAULT_PATH)
    if key not in _CACHE:
        try:
            _CACHE[key] = OODDetectorSet.load(key)
        except (OSError, KeyError, ValueError):
            _CACHE[key] = None
    return _CACHE[key]
