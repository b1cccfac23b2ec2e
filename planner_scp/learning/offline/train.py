"""Supervised training of the warm-start MLP (paper Algorithm 2, offline part).

Targets: cubic coefficients (:mod:`planner_scp.learning.runtime.polyfit`) of each solved trajectory in
time-normalised units (:mod:`planner_scp.learning.runtime.targets`); loss: mean squared error on
targets normalised per coefficient (z-score over the training split); Adam; a seeded random
train/validation/test split of the solved problems; the learning rate halves when validation
loss stalls and training stops (restoring the best weights) when it has not improved for
``patience`` epochs. Everything is seeded, and torch runs deterministically on the CPU.

Besides the losses the sidecar records what matters to a warm start: on the test split, the
RMS position (m) and attitude (rad) error of the replayed guess against the solution, next to
the same error of the cubic fit itself (the floor any cubic predictor has) and of the cold
straight-line guess.

``architecture`` chooses the network: ``mlp`` (the paper's, 20 inputs, one obstacle) or ``set``
(:mod:`planner_scp.learning.runtime.set_model`: attention over every obstacle; its inputs are packed rows
built from the datasets' ``obstacles`` arrays). Everything else -- targets, prior, split, loss,
early stopping, the sidecar's metrics -- is shared.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from planner_scp.core.quaternion import angle_between, normalize, slerp
from planner_scp.learning.offline.dataset import Dataset, load
from planner_scp.learning.runtime import polyfit
from planner_scp.learning.runtime.model import Normalisation, WarmStartMLP, WarmStartModel, network_inputs
from planner_scp.learning.runtime.targets import (
    PRIOR_NAME,
    REST_TO_REST,
    from_normalised,
    prior_coefficients,
    to_normalised,
)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (defaults: those of the shipped model)."""

    seed: int = 0
    epochs: int = 600
    batch_size: int = 128
    learning_rate: float = 1e-3
    weight_decay: float = 0.0
    patience: int = 60  # epochs without validation improvement before stopping
    lr_patience: int = 20  # epochs without improvement before the learning rate halves
    min_learning_rate: float = 1e-5
    val_fraction: float = 0.1
    test_fraction: float = 0.1
    threads: int = 0  # torch intra-op threads for training (0: torch's default)
    prior: bool = True  # learn the residual from the analytic guess (targets.prior_coefficients: DETOUR for the MLP)
    relative_inputs: bool = False  # goal and obstacle relative to the start (model.network_inputs; tried: no gain)
    architecture: str = "mlp"  # "mlp" (WarmStartMLP) or "set" (set_model.ObstacleSetNet)
    set_width: int = 64  # ObstacleSetNet sizes (architecture "set")
    set_layers: int = 1
    set_heads: int = 4


@dataclass
class TrainResult:
    model: WarmStartModel
    metrics: dict[str, Any]
    history: list[dict[str, float]]
    split: dict[str, np.ndarray]


def robot_arrays(data: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """Mass (n,) and principal inertia (n, 3) per row, from the environment of each row."""
    from planner_scp.files.environment import load_environment

    mass = np.zeros(len(data))
    inertia = np.zeros((len(data), 3))
    for env in set(data["environment"]):
        m = data["environment"] == env
        robot = load_environment(str(env)).robot
        mass[m], inertia[m] = robot.mass, robot.inertia
    return mass, inertia


def build_targets(data: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """Inputs (n, 20) and target coefficients (n, 76) of a dataset's rows."""
    mass, inertia = robot_arrays(data)
    xn, un = to_normalised(data["x"], data["u"], data["start"][:, 0:3], data["start_sign"], data["horizon_s"],
                           mass, inertia)
    return data["features"].astype(float), polyfit.fit(xn, un)


def split_indices(n: int, seed: int, val_fraction: float, test_fraction: float) -> dict[str, np.ndarray]:
    """Seeded random train/val/test split of ``n`` rows."""
    perm = np.random.default_rng(seed).permutation(n)
    n_test = round(n * test_fraction)
    n_val = max(1, round(n * val_fraction))
    return {"test": np.sort(perm[:n_test]), "val": np.sort(perm[n_test:n_test + n_val]),
            "train": np.sort(perm[n_test + n_val:])}


def _mse(model: WarmStartModel, x: torch.Tensor, y: torch.Tensor) -> float:
    with torch.no_grad():
        return float(torch.mean((model.predict_normalised(x) - y) ** 2))


def trajectory_errors(data: Dataset, coeffs: np.ndarray) -> dict[str, float]:
    """RMS position (m) and attitude (rad) error of coefficient replays against the stored solutions.

    The raw replay of the predicted cubics (the guess path then makes it agree with the dynamics).
    """
    mass, inertia = robot_arrays(data)
    n = data["u"].shape[1]
    xn, un = polyfit.evaluate(coeffs, n)
    x, _ = from_normalised(xn, un, data["start"][:, 0:3], data["start_sign"], data["horizon_s"], mass, inertia)
    ref = data["x"].astype(float)
    pos = float(np.sqrt(np.mean(np.sum((x[..., 0:3] - ref[..., 0:3]) ** 2, axis=-1))))
    att = float(np.sqrt(np.mean(angle_between(normalize(x[..., 6:10]), ref[..., 6:10]) ** 2)))
    return {"position_rms_m": pos, "attitude_rms_rad": att}


def cold_errors(data: Dataset) -> dict[str, float]:
    """The same errors for the cold straight-line + slerp guess (the baseline to beat)."""
    n = data["u"].shape[1]
    s = np.arange(n + 1) / n
    ref = data["x"].astype(float)
    r = data["start"][:, None, 0:3] + s[None, :, None] * (data["goal"][:, None, 0:3] - data["start"][:, None, 0:3])
    q = np.stack([slerp(a, b, s) for a, b in zip(data["start"][:, 6:10], data["goal"][:, 3:7], strict=True)])
    pos = float(np.sqrt(np.mean(np.sum((r - ref[..., 0:3]) ** 2, axis=-1))))
    att = float(np.sqrt(np.mean(angle_between(q, ref[..., 6:10]) ** 2)))
    return {"position_rms_m": pos, "attitude_rms_rad": att}


ARCHITECTURES = ("mlp", "set")


def model_inputs(data: Dataset, architecture: str) -> np.ndarray:
    """What the network of ``architecture`` reads per row: the 20 features, or packed pose + every obstacle."""
    if architecture not in ARCHITECTURES:
        raise ValueError(f"unknown architecture {architecture!r} (known: {', '.join(ARCHITECTURES)})")
    if architecture == "mlp":
        return data["features"].astype(float)
    from planner_scp.learning.runtime.set_model import dataset_inputs

    return dataset_inputs(data["features"], data["obstacles"])


def _new_model(inputs: np.ndarray, targets: np.ndarray, config: TrainConfig, prior: str | None, frame: str):
    """An untrained model of ``config.architecture`` with normalisation fitted on ``inputs``/``targets``."""
    if config.architecture == "set":
        from planner_scp.learning.runtime.set_model import (
            ObstacleSetNet,
            SetNetConfig,
            SetWarmStartModel,
            fit_normalisation,
        )

        norm, token_norm = fit_normalisation(inputs, targets)
        net = ObstacleSetNet(SetNetConfig(width=config.set_width, heads=config.set_heads, layers=config.set_layers))
        return SetWarmStartModel(net, norm, token_norm, prior=prior)
    norm = Normalisation.fit(network_inputs(inputs, frame), targets)
    return WarmStartModel(WarmStartMLP(), norm, prior=prior, input_frame=frame)


def fit_model(inputs: np.ndarray, targets: np.ndarray, split: dict[str, np.ndarray], config: TrainConfig,
              progress: bool = False) -> tuple[WarmStartModel, list[dict[str, float]]]:
    """Train on ``split['train']`` with early stopping on ``split['val']``; returns the best model."""
    torch.manual_seed(config.seed)
    torch.use_deterministic_algorithms(True)
    if config.threads:
        torch.set_num_threads(config.threads)
    tr, va = split["train"], split["val"]
    prior = (REST_TO_REST if config.architecture == "set" else PRIOR_NAME) if config.prior else None
    if prior:
        targets = targets - prior_coefficients(inputs[..., :20] if prior == PRIOR_NAME else inputs[..., :14], prior)
    frame = "start-relative" if config.relative_inputs else "world"
    model = _new_model(inputs[tr], targets[tr], config, prior, frame)
    norm = model.norm
    to_t = lambda a: torch.as_tensor(a, dtype=torch.float32)
    x_tr, x_va = to_t(inputs[tr]), to_t(inputs[va])
    y_tr = to_t(norm.normalise_outputs(targets[tr]))
    y_va = to_t(norm.normalise_outputs(targets[va]))
    opt = torch.optim.Adam(model.net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=config.lr_patience,
                                                       min_lr=config.min_learning_rate)
    gen = torch.Generator().manual_seed(config.seed)
    best, best_state, best_epoch = math.inf, None, -1
    model.net.eval()
    history: list[dict[str, float]] = [{"epoch": -1, "train_mse": _mse(model, x_tr, y_tr), "val_mse": _mse(model, x_va, y_va),
                                        "lr": config.learning_rate}]  # the untrained network
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.epochs, unit="epoch", desc="train", dynamic_ncols=True)
    for epoch in range(config.epochs):
        model.net.train()
        order = torch.randperm(len(tr), generator=gen)
        total = 0.0
        for start in range(0, len(tr), config.batch_size):
            idx = order[start:start + config.batch_size]
            opt.zero_grad()
            loss = torch.mean((model.predict_normalised(x_tr[idx]) - y_tr[idx]) ** 2)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        model.net.eval()
        val = _mse(model, x_va, y_va)
        sched.step(val)
        history.append({"epoch": epoch, "train_mse": total / len(tr), "val_mse": val, "lr": opt.param_groups[0]["lr"]})
        if val < best:
            best, best_epoch = val, epoch
            best_state = {k: v.detach().clone() for k, v in model.net.state_dict().items()}
        if bar is not None:
            bar.update(1)
            bar.set_postfix(train=f"{total / len(tr):.4f}", val=f"{val:.4f}", best=f"{best:.4f}@{best_epoch}")
        if epoch - best_epoch >= config.patience:
            break
    if bar is not None:
        bar.close()
    if best_state is not None:
        model.net.load_state_dict(best_state)
    model.net.eval()
    return model, history


def _set_input_range(packed: np.ndarray) -> dict[str, Any]:
    """Per-feature range of the pose and of the boxes' centre/size (over real boxes), and the most boxes seen."""
    boxes = packed[:, 14:].reshape(len(packed), -1, 6)
    real = boxes[~np.isnan(boxes).any(axis=-1)]
    return {"pose_min": packed[:, :14].min(axis=0).tolist(), "pose_max": packed[:, :14].max(axis=0).tolist(),
            "box_min": real.min(axis=0).tolist() if len(real) else None,
            "box_max": real.max(axis=0).tolist() if len(real) else None,
            "max_obstacles": int((~np.isnan(boxes).any(axis=-1)).sum(axis=1).max(initial=0))}


def train(datasets: str | Path | Sequence[str | Path], output: str | Path | None, config: TrainConfig | None = None,
          progress: bool = False) -> TrainResult:
    """Load solved problems, fit targets, train, evaluate on the test split, save ``output``.pt/.json."""
    config = config or TrainConfig()
    t0 = time.perf_counter()
    data = load(datasets, solved_only=True)
    if len(data) < 10:
        raise ValueError(f"only {len(data)} solved problems: too few to train")
    _, targets = build_targets(data)
    inputs = model_inputs(data, config.architecture)
    split = split_indices(len(data), config.seed, config.val_fraction, config.test_fraction)
    model, history = fit_model(inputs, targets, split, config, progress)
    norm = model.norm
    to_t = lambda a: torch.as_tensor(a, dtype=torch.float32)

    residual = targets - model.prior_of(inputs)

    def mse(idx: np.ndarray) -> float:
        return _mse(model, to_t(inputs[idx]), to_t(norm.normalise_outputs(residual[idx]))) if len(idx) else math.nan

    best = min(history[1:], key=lambda h: h["val_mse"])
    metrics: dict[str, Any] = {
        "rows": {"solved": len(data), **{k: len(v) for k, v in split.items()}},
        "epochs_run": len(history) - 1, "best_epoch": int(best["epoch"]),
        "val_mse_untrained": history[0]["val_mse"],
        "mse_normalised": {k: mse(v) for k, v in split.items()},
        "train_time_s": time.perf_counter() - t0,
    }
    test = split["test"] if len(split["test"]) else split["val"]
    sub = data.subset(test)
    pred = model.predict(inputs[test])
    metrics["test_trajectory_error"] = {"network": trajectory_errors(sub, pred),
                                        "cubic_fit": trajectory_errors(sub, targets[test]),
                                        "prior_only": trajectory_errors(sub, model.prior_of(inputs[test]) if model.prior else prior_coefficients(inputs[test][..., :14], REST_TO_REST)),
                                        "cold_guess": cold_errors(sub)}
    groups = {}
    for env in sorted(set(sub["environment"])):
        for cat in sorted(set(sub["category"])):
            m = (sub["environment"] == env) & (sub["category"] == cat)
            if m.any():
                groups[f"{env}/{cat}"] = {"rows": int(m.sum()), "mse_normalised": mse(test[m]),
                                          **trajectory_errors(sub.subset(m), pred[m])}
    metrics["test_by_group"] = groups
    if output is not None:
        import planner_scp

        model.save(output, extra={
            "package_version": planner_scp.__version__,
            "dataset": {"directories": [str(Path(d)) for d in ([datasets] if isinstance(datasets, (str, Path)) else datasets)],
                        "manifest_sha256": data.manifest_sha256, "num_knots": int(data["u"].shape[1]),
                        "solved_rows": len(data)},
            "training": asdict(config),
            "metrics": metrics,
            "input_range": {"min": inputs[split["train"]][:, :20].min(axis=0).tolist(),
                            "max": inputs[split["train"]][:, :20].max(axis=0).tolist()}
            if config.architecture == "mlp" else _set_input_range(inputs[split["train"]]),
        })
    return TrainResult(model, metrics, history, split)
