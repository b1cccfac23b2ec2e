"""The warm-start network (paper: MLP 20 -> 256 -> 512 -> 256 -> 76, ReLU, uniform init) and its files.

A model is two files with a common prefix:

* ``PREFIX.pt``   the ``state_dict`` only (tensors; loaded with ``torch.load(weights_only=True)``,
  so loading never runs pickled code);
* ``PREFIX.json`` the sidecar: architecture, input and output normalisation (mean/std), the
  input layout and no-obstacle sentinel (:mod:`planner_scp.learning.runtime.features`), the output
  layout (:mod:`planner_scp.learning.runtime.polyfit`) and units (:mod:`planner_scp.learning.runtime.targets`),
  the SHA-256 of the training data manifest and of the weights file, training settings and
  metrics.

The network maps normalised inputs to the normalised *residual* of the coefficients from an
analytic rest-to-rest guess (:func:`planner_scp.learning.runtime.targets.prior_coefficients`);
:meth:`WarmStartModel.predict` applies the maps and adds the prior back, so callers see
features in and monomial coefficients (target units) out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from planner_scp.core.problem import PlanProblem
from planner_scp.learning.runtime import polyfit
from planner_scp.learning.runtime.features import FEATURE_NAMES, NO_OBSTACLE, NUM_FEATURES, encode
from planner_scp.learning.runtime.model_files import read_model_files, write_model_files
from planner_scp.learning.runtime.targets import PRIOR_NAME, PRIORS, prior_coefficients

HIDDEN = (256, 512, 256)


class WarmStartMLP(nn.Module):
    """Fully connected ReLU network; weights He-uniform (uniform on +-sqrt(6 / fan_in)), biases zero.

    The paper says "uniformly initialised"; He-uniform is the uniform law that keeps ReLU
    activations at unit scale through the three hidden layers.
    """

    def __init__(self, n_in: int = NUM_FEATURES, hidden: tuple[int, ...] = HIDDEN,
                 n_out: int = polyfit.NUM_COEFFICIENTS):
        super().__init__()
        sizes = (n_in, *hidden, n_out)
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            layers.append(nn.Linear(sizes[i], sizes[i + 1]))
            if i < len(sizes) - 2:
                layers.append(nn.ReLU())
        self.net = nn.Sequential(*layers)
        self.sizes = sizes
        for layer in self.net:
            if isinstance(layer, nn.Linear):
                nn.init.kaiming_uniform_(layer.weight, nonlinearity="relu")
                nn.init.zeros_(layer.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


#: rows: the orthonormal shifted Legendre polynomials on [0, 1] in monomial coefficients (P_k = sum_j L[k, j] tau^j)
LEGENDRE = np.array([[1.0, 0.0, 0.0, 0.0],
                     [-1.0, 2.0, 0.0, 0.0],
                     [1.0, -6.0, 6.0, 0.0],
                     [-1.0, 12.0, -30.0, 20.0]]) * np.sqrt([1.0, 3.0, 5.0, 7.0])[:, None]
#: monomial coefficients c (4,) -> Legendre coefficients a = TO_LEGENDRE @ c  (c = LEGENDRE.T @ a)
TO_LEGENDRE = np.linalg.inv(LEGENDRE.T)


@dataclass
class Normalisation:
    """Affine normalisation of inputs (z-score per feature) and outputs (what the MSE is taken on).

    Outputs: the mean coefficient vector is removed, each dimension's cubic is rewritten in the
    orthonormal shifted Legendre basis on [0, 1] (``LEGENDRE``) and divided by that dimension's
    spread (``output_scale``: RMS deviation of its values from the mean trajectory over the
    training set). The MSE on these 76 numbers is then exactly the time-averaged squared
    trajectory error relative to each dimension's natural size. Per-coefficient z-scores of the
    monomial coefficients, the obvious alternative, let nearly deterministic coefficients
    (``r(0) - r0`` is zero up to the fit residual) and the large, mutually cancelling tau^2/tau^3
    coefficients dominate the loss. Spreads below ``floor`` become 1 (e.g. out-of-plane
    components in a planar-only training set).
    """

    input_mean: np.ndarray
    input_std: np.ndarray
    output_mean: np.ndarray  # (76,) monomial coefficients
    output_scale: np.ndarray  # (19,) one per trajectory dimension

    @staticmethod
    def fit(inputs: np.ndarray, outputs: np.ndarray, floor: float = 1e-3) -> Normalisation:
        im, isd = inputs.mean(axis=0), inputs.std(axis=0)
        isd = np.where(isd > floor, isd, 1.0)
        om = outputs.mean(axis=0)
        a = _to_legendre(outputs - om)  # (n, 19, 4)
        scale = np.sqrt(np.mean(a ** 2, axis=(0, 2)))  # predicting the mean trajectory gives MSE 1
        return Normalisation(im, isd, om, np.where(scale > floor, scale, 1.0))

    def normalise_outputs(self, coeffs: np.ndarray) -> np.ndarray:
        """Monomial coefficients (..., 76) -> normalised targets (..., 76)."""
        a = _to_legendre(np.asarray(coeffs, float) - self.output_mean) / self.output_scale[:, None]
        return a.reshape(*a.shape[:-2], polyfit.NUM_COEFFICIENTS)

    def denormalise_outputs(self, z: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`normalise_outputs`."""
        z = np.asarray(z, float)
        a = z.reshape(*z.shape[:-1], polyfit.NUM_DIMS, polyfit.NUM_POWERS) * self.output_scale[:, None]
        c = np.einsum("kj,...dk->...dj", LEGENDRE, a)
        return c.reshape(*z.shape[:-1], polyfit.NUM_COEFFICIENTS) + self.output_mean

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {k: np.asarray(getattr(self, k), float).tolist()
                             for k in ("input_mean", "input_std", "output_mean", "output_scale")}
        d["output_basis"] = {"name": "orthonormal shifted Legendre on [0, 1]", "monomial_rows": LEGENDRE.tolist()}
        d["formula"] = ("x_n = (f - input_mean) / input_std; z[4d+k] = a_dk / output_scale[d] with "
                        "c_d - output_mean_d = sum_k a_dk * monomial_rows[k]")
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Normalisation:
        return Normalisation(*(np.asarray(d[k], float) for k in ("input_mean", "input_std", "output_mean", "output_scale")))


def _to_legendre(c: np.ndarray) -> np.ndarray:
    """Monomial coefficients (..., 76) -> Legendre coefficients (..., 19, 4)."""
    c = c.reshape(*c.shape[:-1], polyfit.NUM_DIMS, polyfit.NUM_POWERS)
    return np.einsum("kj,...dj->...dk", TO_LEGENDRE, c)


INPUT_FRAMES = ("world", "start-relative")


def network_inputs(features, frame: str):
    """The 20 features as the network sees them (numpy array or torch tensor, (..., 20)).

    ``world``: as encoded. ``start-relative``: the goal position and the obstacle centre are
    given relative to the start position (``r1 - r0``, ``c - r0``; the start position itself
    stays). Same information, but what shapes the trajectory -- the displacement and where the
    obstacle sits along it -- becomes one input each instead of a difference the first layer has
    to form, and it is the same in the 3-D JEM and on the granite table.
    """
    if frame == "world":
        return features
    out = features.clone() if isinstance(features, torch.Tensor) else np.array(features, dtype=float)
    out[..., 7:10] = features[..., 7:10] - features[..., 0:3]
    out[..., 14:17] = features[..., 14:17] - features[..., 0:3]
    return out


@dataclass
class WarmStartModel:
    """Network plus normalisation plus metadata; what training writes and the warm start loads."""

    net: WarmStartMLP
    norm: Normalisation
    metadata: dict[str, Any] = field(default_factory=dict)
    prior: str | None = PRIOR_NAME  # the network predicts the residual from this analytic guess
    input_frame: str = "world"  # see network_inputs

    def __post_init__(self) -> None:
        if self.prior not in (None, *PRIORS):
            raise ValueError(f"unknown output prior {self.prior!r} (known: {', '.join(PRIORS)})")
        if self.input_frame not in INPUT_FRAMES:
            raise ValueError(f"unknown input frame {self.input_frame!r} (known: {', '.join(INPUT_FRAMES)})")
        self.net.eval()
        self._in_mean = torch.as_tensor(self.norm.input_mean, dtype=torch.float32)
        self._in_std = torch.as_tensor(self.norm.input_std, dtype=torch.float32)

    @staticmethod
    def encode(problem: PlanProblem) -> tuple[np.ndarray, float]:
        """The model's input for ``problem``: :func:`planner_scp.learning.runtime.features.encode` (20 numbers)."""
        return encode(problem)

    def predict_normalised(self, features: torch.Tensor) -> torch.Tensor:
        """Normalised outputs for raw features (used by training's evaluation, differentiable)."""
        return self.net((network_inputs(features, self.input_frame) - self._in_mean) / self._in_std)

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Coefficients (..., 76) in target units for features (..., 20)."""
        f = np.asarray(features, dtype=np.float32)
        with torch.inference_mode():
            out = self.predict_normalised(torch.from_numpy(f.reshape(-1, NUM_FEATURES))).numpy()
        coeffs = self.norm.denormalise_outputs(out).reshape(*f.shape[:-1], polyfit.NUM_COEFFICIENTS)
        return coeffs + self.prior_of(features)

    def prior_of(self, features: np.ndarray) -> np.ndarray:
        """The analytic part of the prediction (zeros when the model has no prior)."""
        f = np.asarray(features, dtype=float)
        return prior_coefficients(f, self.prior) if self.prior else np.zeros(f.shape[:-1] + (polyfit.NUM_COEFFICIENTS,))

    # ------------------------------------------------------------------ files
    def save(self, prefix: str | Path, extra: dict[str, Any] | None = None) -> tuple[Path, Path]:
        """Write ``PREFIX.pt`` and ``PREFIX.json`` atomically; returns both paths."""
        meta = dict(self.metadata)
        meta.update(extra or {})
        meta.update({
            "architecture": {"class": "WarmStartMLP", "sizes": list(self.net.sizes), "activation": "relu",
                             "init": "he-uniform weights, zero biases"},
            "inputs": {"names": list(FEATURE_NAMES), "no_obstacle": NO_OBSTACLE, "frame": self.input_frame,
                       "note": "start q sign: qw >= 0; goal q sign: q0 . q1 >= 0; see planner_scp.learning.runtime.features"},
            "outputs": {"layout": polyfit.COEFFICIENT_LAYOUT,
                        "units": "r - r0, v T, s q, w T, F T^2 / m, M T^2 / J (planner_scp.learning.runtime.targets)",
                        "prior": self.prior,
                        "prediction": "coefficients = prior(features) + denormalise(network(normalised features))"},
            "normalisation": self.norm.to_dict(),
        })
        pt, js, self.metadata = write_model_files(prefix, self.net, meta)
        return pt, js

    @staticmethod
    def load(path: str | Path, check_hash: bool = True) -> WarmStartModel:
        """Load ``PREFIX`` (or ``PREFIX.pt`` / ``PREFIX.json``) without executing pickled code."""
        meta, pt, js = read_model_files(path, check_hash)
        cls = meta.get("architecture", {}).get("class", "WarmStartMLP")
        if cls != "WarmStartMLP":
            raise ValueError(f"{js}: architecture {cls!r} is not the MLP; load it with planner_scp.learning.runtime.loader.load_model")
        return WarmStartModel.from_files(meta, pt)

    @staticmethod
    def from_files(meta: dict[str, Any], pt: Path) -> WarmStartModel:
        """Build from an already read and checked sidecar and its weights file."""
        sizes = meta["architecture"]["sizes"]
        net = WarmStartMLP(sizes[0], tuple(sizes[1:-1]), sizes[-1])
        net.load_state_dict(torch.load(pt, map_location="cpu", weights_only=True))
        prior = meta.get("outputs", {}).get("prior")
        frame = meta.get("inputs", {}).get("frame", "world")
        return WarmStartModel(net, Normalisation.from_dict(meta["normalisation"]), meta, prior, frame)
