"""Out-of-distribution score of the learned warm start's input, with a calibrated threshold.

Score: the mean distance from a problem's 20 input features (:mod:`planner_scp.learning.features`)
to its ``k`` nearest training inputs of the same environment, each feature divided by its training
standard deviation in that environment (the ISS and the granite table have scales a factor ten
apart, so one joint scaling would make the table's obstacles invisible).
The threshold is the ``quantile`` of the same score over held-out *validation* inputs (problems
from the training distribution the reference set has not seen), so that by construction about
``1 - quantile`` of in-distribution problems are flagged. ``auto`` drops the network's candidate
when the score passes the threshold: a guess the network was never trained for is not trusted.

File: ``default_ood.npz`` beside the model (per environment: reference points, scales, threshold).
``planner-scp ood-fit DATASET_DIR... -o planner_scp/models/default_ood.npz`` builds it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner_scp.core.atomic import atomic_open
from planner_scp.core.problem import PlanProblem
from planner_scp.learning.features import encode

DEFAULT_PATH = Path(__file__).resolve().parents[1] / "models" / "default_ood.npz"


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


def fit_per_environment(features: np.ndarray, environments: np.ndarray, **kw) -> OODDetectorSet:
    envs = np.asarray(environments).astype(str)
    return OODDetectorSet({e: fit(features[envs == e], **kw) for e in sorted(set(envs))})


def fit(features: np.ndarray, k: int = 5, quantile: float = 0.99, validation_fraction: float = 0.2,
        max_reference: int = 6000, seed: int = 0) -> OODDetector:
    """Reference set and threshold from training inputs (rows of ``features``)."""
    x = np.asarray(features, float)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(x))
    n_val = max(1, int(validation_fraction * len(x)))
    val, ref = x[order[:n_val]], x[order[n_val:]][:max_reference]
    mean = ref.mean(axis=0)
    scale = np.maximum(ref.std(axis=0), 1e-3)
    probe = OODDetector(((ref - mean) / scale).astype(np.float32), mean, scale, threshold=np.inf, k=k,
                        quantile=quantile)
    threshold = float(np.quantile(probe.score(val), quantile))
    return OODDetector(probe.reference, mean, scale, threshold, k, quantile)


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


def _cmd_fit(args: argparse.Namespace) -> int:
    from planner_scp.learning.dataset import load

    data = load(args.datasets)
    dets = fit_per_environment(data["features"], data["environment"], k=args.k, quantile=args.quantile)
    dets.save(args.output)
    for env, det in dets.detectors.items():
        print(f"OOD detector {env}: {len(det.reference)} reference inputs, k = {det.k}, threshold "
              f"{det.threshold:.3f} (the {det.quantile:.0%} quantile of validation scores)")
    print(f"-> {args.output}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ood-fit", help="fit the warm start's out-of-distribution detector on a dataset")
    p.add_argument("datasets", nargs="+", help="dataset directories (planner-scp dataset)")
    p.add_argument("-o", "--output", default=str(DEFAULT_PATH))
    p.add_argument("--k", type=int, default=5)
    p.add_argument("--quantile", type=float, default=0.99)
    p.set_defaults(func=_cmd_fit)
