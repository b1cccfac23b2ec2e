"""Fitting the out-of-distribution detector of the learned warm start (``planner-scp ood-fit``).

The reference set is the training inputs of each environment, the threshold the ``quantile`` of the
score over held-out validation inputs (:mod:`planner_scp.learning.runtime.ood` says what the score is).
"""

from __future__ import annotations

import argparse

import numpy as np

from planner_scp.learning.runtime.ood import DEFAULT_PATH, OODDetector, OODDetectorSet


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


def _cmd_fit(args: argparse.Namespace) -> int:
    from planner_scp.learning.offline.dataset import load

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
