"""A warm-start network over any number of obstacles: attention pooling over obstacle tokens.

The paper's MLP (:mod:`planner_scp.learning.runtime.model`) sees one obstacle, the box nearest the
straight start-goal line; with two or three boxes in the way it cannot know about the others.
This model reads the start/goal pose and a *set* of boxes, of any size (0 .. ``MAX_OBSTACLES``),
and is invariant to their order:

* **pose** (the first 14 features of :func:`planner_scp.learning.runtime.features.encode`: ``r0, q0, r1,
  q1`` with the same quaternion sign rules) -> MLP -> ``e_pose`` (``width``);
* **each box** -> token features (``TOKEN_NAMES``: centre and size, centre relative to the start,
  where the centre projects on the start-goal segment and how far it is from the line, the
  sampled signed distance from the segment to the box, and the segment length) -> a shared MLP ->
  one token per box;
* ``layers`` rounds of self-attention among the tokens (boxes that form a gap together), then
  **attention pooling** with the query made from ``e_pose``. A learned *null token* is always
  present, so the no-obstacle case (and the weight not given to any box) has somewhere to go and
  the softmax never runs over an empty set;
* head MLP on ``[e_pose, pooled]`` -> the 76 normalised coefficients.

Targets, the analytic prior (the network predicts the residual from
:func:`planner_scp.learning.runtime.targets.prior_coefficients`, which reads only the pose), output
normalisation (:class:`planner_scp.learning.runtime.model.Normalisation`) and the replay
(:func:`planner_scp.learning.runtime.warm_start.trajectory_from_coefficients`) are those of the MLP, so
both models are interchangeable behind ``initial_guess: nn`` / ``model_path``.

**Packed input** (what :meth:`SetWarmStartModel.predict` takes and training stores): a row of
``14 + 6 K`` numbers, the pose then ``K`` boxes as ``(centre, size)``; absent boxes are NaN (so
rows with different counts stack into one array). :func:`encode_set` packs a problem.

Files: same rules as the MLP (``PREFIX.pt`` state_dict loaded with ``weights_only=True``,
``PREFIX.json`` sidecar with architecture, normalisation, data manifest hash, metrics); the
sidecar's ``architecture.class`` is ``ObstacleSetNet`` and
:func:`planner_scp.learning.runtime.loader.load_model` dispatches on it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from planner_scp.core.problem import PlanProblem
from planner_scp.learning.runtime import polyfit
from planner_scp.learning.runtime.features import FEATURE_NAMES, encode
from planner_scp.learning.runtime.model import Normalisation
from planner_scp.learning.runtime.model_files import read_model_files, write_model_files
from planner_scp.learning.runtime.targets import REST_TO_REST, prior_coefficients

ARCHITECTURE = "ObstacleSetNet"
NUM_POSE = 14
POSE_NAMES = FEATURE_NAMES[:NUM_POSE]
BOX_NAMES = ("cx", "cy", "cz", "sx", "sy", "sz")
TOKEN_NAMES = ("cx", "cy", "cz", "sx", "sy", "sz", "cx-r0x", "cy-r0y", "cz-r0z", "along", "off_line",
               "segment_sd", "length")
NUM_TOKEN = len(TOKEN_NAMES)
MAX_OBSTACLES = 64  # as planner_scp.core.problem.MAX_OBSTACLES
_SEGMENT_SAMPLES = 17


@dataclass(frozen=True)
class SetNetConfig:
    """Sizes of :class:`ObstacleSetNet` (defaults: the shipped ``obstacle_set`` model)."""

    width: int = 64  # pose and token embedding size
    heads: int = 4
    layers: int = 1  # self-attention rounds among the obstacle tokens before pooling
    head_hidden: tuple[int, ...] = (256, 256)


def _mlp(sizes: tuple[int, ...], final_relu: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        lin = nn.Linear(sizes[i], sizes[i + 1])
        nn.init.kaiming_uniform_(lin.weight, nonlinearity="relu")
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if i < len(sizes) - 2 or final_relu:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class MaskedAttention(nn.Module):
    """Multi-head scaled dot-product attention with a key padding mask, in plain tensor ops.

    Written out instead of ``nn.MultiheadAttention`` because the latter's inference fast path
    rejects some mask shapes (a set holding only the null token) and differs numerically from its
    training path; this one is the same code in training and inference, for any number of keys.
    """

    def __init__(self, width: int, heads: int):
        super().__init__()
        if width % heads:
            raise ValueError(f"width {width} is not a multiple of heads {heads}")
        self.heads = heads
        self.q, self.k, self.v, self.out = (nn.Linear(width, width) for _ in range(4))

    def forward(self, query: torch.Tensor, keys: torch.Tensor, ignore: torch.Tensor) -> torch.Tensor:
        """``query`` (B, Lq, w), ``keys`` (B, L, w), ``ignore`` (B, L) True for padding -> (B, Lq, w)."""
        b, lq, w = query.shape
        h, d = self.heads, w // self.heads
        split = lambda t: t.reshape(b, t.shape[1], h, d).transpose(1, 2)  # (B, h, L, d)
        q, k, v = split(self.q(query)), split(self.k(keys)), split(self.v(keys))
        scores = (q @ k.transpose(-1, -2)) / d ** 0.5  # (B, h, Lq, L)
        scores = scores.masked_fill(ignore[:, None, None, :], float("-inf"))
        out = torch.softmax(scores, dim=-1) @ v  # (B, h, Lq, d)
        return self.out(out.transpose(1, 2).reshape(b, lq, w))


class ObstacleSetNet(nn.Module):
    """Normalised pose (B, 14) + normalised tokens (B, K, 13) + mask (B, K, True = box present) -> (B, 76)."""

    def __init__(self, config: SetNetConfig = SetNetConfig(), n_out: int = polyfit.NUM_COEFFICIENTS):
        super().__init__()
        w = config.width
        self.config = config
        self.pose = _mlp((NUM_POSE, w, w), final_relu=True)
        self.token = _mlp((NUM_TOKEN, w, w), final_relu=True)
        self.self_attn = nn.ModuleList(MaskedAttention(w, config.heads) for _ in range(config.layers))
        self.self_ff = nn.ModuleList(_mlp((w, w, w)) for _ in range(config.layers))
        self.norms = nn.ModuleList(nn.LayerNorm(w) for _ in range(2 * config.layers))
        self.null = nn.Parameter(torch.zeros(1, 1, w))
        self.query = nn.Linear(w, w)
        self.pool = MaskedAttention(w, config.heads)
        self.head = _mlp((2 * w, *config.head_hidden, n_out))

    def forward(self, pose: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        e = self.pose(pose)
        t = self.token(tokens)  # (B, K, w)
        t = torch.cat([self.null.expand(t.shape[0], 1, -1), t], dim=1)
        never = torch.zeros(mask.shape[0], 1, dtype=torch.bool, device=mask.device)
        pad = torch.cat([never, ~mask], dim=1)  # True = ignore; the null token never is
        for i, (attn, ff) in enumerate(zip(self.self_attn, self.self_ff, strict=True)):
            t = self.norms[2 * i](t + attn(t, t, pad))
            t = self.norms[2 * i + 1](t + ff(t))
        pooled = self.pool(self.query(e)[:, None, :], t, pad)[:, 0]
        return self.head(torch.cat([e, pooled], dim=-1))


def pack(pose: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Pose (..., 14) and boxes (..., K, 6) as ``(centre, size)`` (NaN rows absent) -> packed (..., 14 + 6K)."""
    boxes = np.asarray(boxes, float)
    return np.concatenate([np.asarray(pose, float), boxes.reshape(*boxes.shape[:-2], -1)], axis=-1)


def boxes_from_corners(corners: np.ndarray) -> np.ndarray:
    """``min``/``max`` rows (..., K, 6) (the dataset's ``obstacles``) -> ``(centre, size)`` rows (NaN stays NaN)."""
    c = np.asarray(corners, float)
    return np.concatenate([(c[..., 0:3] + c[..., 3:6]) / 2, c[..., 3:6] - c[..., 0:3]], axis=-1)


def encode_set(problem: PlanProblem) -> tuple[np.ndarray, float]:
    """``(packed (14 + 6K,), start_sign)`` of a problem with K obstacles (K may be 0)."""
    feats, sign = encode(problem)
    boxes = np.array([np.concatenate([b.center, b.size]) for b in problem.obstacles]).reshape(-1, 6)
    return pack(feats[:NUM_POSE], boxes), sign


def _unpack(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Packed (B, 14 + 6K) -> pose (B, 14), raw boxes (B, K, 6) with NaN zeroed, mask (B, K)."""
    pose = x[:, :NUM_POSE]
    boxes = x[:, NUM_POSE:].reshape(x.shape[0], -1, 6)
    mask = ~torch.isnan(boxes).any(dim=-1)
    return pose, torch.where(mask[..., None], boxes, torch.zeros_like(boxes)), mask


def token_features(pose: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Raw token features (B, K, 13) (``TOKEN_NAMES``) from the pose (B, 14) and boxes (B, K, 6), vectorised.

    The derived numbers (position along and off the start-goal line, segment-to-box signed
    distance) are what decides whether and how a box bends the path; giving them directly saves
    the small dataset from having to teach the network the geometry.
    """
    r0, r1 = pose[:, None, 0:3], pose[:, None, 7:10]
    c, size = boxes[..., 0:3], boxes[..., 3:6]
    d = r1 - r0
    length = torch.linalg.norm(d, dim=-1, keepdim=True).clamp_min(1e-6)
    rel = c - r0
    along = torch.sum(rel * d, dim=-1, keepdim=True) / length ** 2
    off = torch.linalg.norm(rel - along * d, dim=-1, keepdim=True)
    s = torch.linspace(0.0, 1.0, _SEGMENT_SAMPLES, dtype=pose.dtype)[None, None, :, None]
    pts = r0[:, :, None, :] + s * d[:, :, None, :]  # (B, 1, S, 3)
    q = torch.abs(pts - c[:, :, None, :]) - size[:, :, None, :] / 2  # (B, K, S, 3)
    sd = torch.linalg.norm(q.clamp_min(0.0), dim=-1) + torch.amax(q, dim=-1).clamp_max(0.0)
    seg_sd = torch.amin(sd, dim=-1, keepdim=True)
    return torch.cat([c, size, rel, along, off, seg_sd, length.expand_as(off)], dim=-1)


@dataclass
class TokenNormalisation:
    """z-score of the token features over every real box of the training split."""

    mean: np.ndarray
    std: np.ndarray

    @staticmethod
    def fit(tokens: np.ndarray, floor: float = 1e-3) -> TokenNormalisation:
        if tokens.shape[0] == 0:
            return TokenNormalisation(np.zeros(NUM_TOKEN), np.ones(NUM_TOKEN))
        sd = tokens.std(axis=0)
        return TokenNormalisation(tokens.mean(axis=0), np.where(sd > floor, sd, 1.0))

    def to_dict(self) -> dict[str, Any]:
        return {"names": list(TOKEN_NAMES), "mean": self.mean.tolist(), "std": self.std.tolist()}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> TokenNormalisation:
        return TokenNormalisation(np.asarray(d["mean"], float), np.asarray(d["std"], float))


@dataclass
class SetWarmStartModel:
    """:class:`ObstacleSetNet` plus normalisation and metadata; the same interface as ``WarmStartModel``.

    ``norm.input_mean``/``input_std`` hold the 14 pose features' z-score, ``token_norm`` the
    tokens'; outputs as the MLP. ``predict`` takes packed rows (:func:`pack`), any K.
    """

    net: ObstacleSetNet
    norm: Normalisation
    token_norm: TokenNormalisation
    metadata: dict[str, Any] = field(default_factory=dict)
    prior: str | None = REST_TO_REST  # reads the pose only: the boxes reach the network as tokens

    def __post_init__(self) -> None:
        if self.prior not in (None, REST_TO_REST):
            raise ValueError(f"unknown output prior {self.prior!r} (known: {REST_TO_REST})")
        self.net.eval()
        f32 = lambda a: torch.as_tensor(np.asarray(a, float), dtype=torch.float32)
        self._pose_mean, self._pose_std = f32(self.norm.input_mean), f32(self.norm.input_std)
        self._tok_mean, self._tok_std = f32(self.token_norm.mean), f32(self.token_norm.std)

    @staticmethod
    def encode(problem: PlanProblem) -> tuple[np.ndarray, float]:
        """The model's input for ``problem`` (:func:`encode_set`)."""
        return encode_set(problem)

    def predict_normalised(self, packed: torch.Tensor) -> torch.Tensor:
        """Normalised outputs for packed raw rows (B, 14 + 6K) (training's evaluation, differentiable)."""
        pose, boxes, mask = _unpack(packed)
        tokens = (token_features(pose, boxes) - self._tok_mean) / self._tok_std
        tokens = torch.where(mask[..., None], tokens, torch.zeros_like(tokens))
        return self.net((pose - self._pose_mean) / self._pose_std, tokens, mask)

    def predict(self, packed: np.ndarray) -> np.ndarray:
        """Coefficients (..., 76) in target units for packed rows (..., 14 + 6K)."""
        f = np.asarray(packed, dtype=float)
        if (f.shape[-1] - NUM_POSE) % 6:
            raise ValueError(f"packed input needs 14 + 6K numbers per row, got {f.shape[-1]}")
        flat = f.reshape(-1, f.shape[-1])
        with torch.inference_mode():
            out = self.predict_normalised(torch.as_tensor(flat, dtype=torch.float32)).numpy()
        coeffs = self.norm.denormalise_outputs(out).reshape(*f.shape[:-1], polyfit.NUM_COEFFICIENTS)
        return coeffs + self.prior_of(f)

    def prior_of(self, packed: np.ndarray) -> np.ndarray:
        """The analytic part of the prediction (reads the pose only; zeros when the model has no prior)."""
        f = np.asarray(packed, dtype=float)[..., :NUM_POSE]
        return prior_coefficients(f, self.prior) if self.prior else np.zeros(f.shape[:-1] + (polyfit.NUM_COEFFICIENTS,))

    # ------------------------------------------------------------------ files
    def save(self, prefix: str | Path, extra: dict[str, Any] | None = None) -> tuple[Path, Path]:
        """Write ``PREFIX.pt`` and ``PREFIX.json`` atomically; returns both paths."""
        meta = dict(self.metadata)
        meta.update(extra or {})
        cfg = asdict(self.net.config)
        cfg["head_hidden"] = list(cfg["head_hidden"])
        meta.update({
            "architecture": {"class": ARCHITECTURE, **cfg, "activation": "relu",
                             "pooling": "multi-head attention, query from the pose embedding, learned null token",
                             "init": "he-uniform weights, zero biases (linear layers outside attention)"},
            "inputs": {"packed": "pose (14) then K boxes (centre 3, size 3); NaN rows = absent; any K",
                       "pose_names": list(POSE_NAMES), "box_names": list(BOX_NAMES), "tokens": list(TOKEN_NAMES),
                       "max_obstacles": MAX_OBSTACLES,
                       "note": "start q sign: qw >= 0; goal q sign: q0 . q1 >= 0; see planner_scp.learning.runtime.features"},
            "outputs": {"layout": polyfit.COEFFICIENT_LAYOUT,
                        "units": "r - r0, v T, s q, w T, F T^2 / m, M T^2 / J (planner_scp.learning.runtime.targets)",
                        "prior": self.prior,
                        "prediction": "coefficients = prior(pose) + denormalise(network(normalised pose, tokens))"},
            "normalisation": self.norm.to_dict(),
            "token_normalisation": self.token_norm.to_dict(),
        })
        pt, js, self.metadata = write_model_files(prefix, self.net, meta)
        return pt, js

    @staticmethod
    def from_files(meta: dict[str, Any], pt: Path) -> SetWarmStartModel:
        """Build from an already read and checked sidecar and its weights file (see ``loader.load_model``)."""
        a = meta["architecture"]
        if a.get("class") != ARCHITECTURE:
            raise ValueError(f"{pt}: architecture {a.get('class')!r} is not {ARCHITECTURE}")
        config = SetNetConfig(int(a["width"]), int(a["heads"]), int(a["layers"]), tuple(int(h) for h in a["head_hidden"]))
        net = ObstacleSetNet(config)
        net.load_state_dict(torch.load(pt, map_location="cpu", weights_only=True))
        return SetWarmStartModel(net, Normalisation.from_dict(meta["normalisation"]),
                                 TokenNormalisation.from_dict(meta["token_normalisation"]), meta,
                                 meta.get("outputs", {}).get("prior"))

    @staticmethod
    def load(path: str | Path, check_hash: bool = True) -> SetWarmStartModel:
        """Load ``PREFIX`` (or ``PREFIX.pt`` / ``PREFIX.json``) without executing pickled code."""
        meta, pt, _ = read_model_files(path, check_hash)
        return SetWarmStartModel.from_files(meta, pt)


def fit_normalisation(packed: np.ndarray, residual_targets: np.ndarray) -> tuple[Normalisation, TokenNormalisation]:
    """Pose/output normalisation (as the MLP's) and the token z-score, from training rows."""
    norm = Normalisation.fit(packed[:, :NUM_POSE], residual_targets)
    with torch.no_grad():
        pose, boxes, mask = _unpack(torch.as_tensor(packed, dtype=torch.float64))
        tokens = token_features(pose, boxes)[mask].numpy()
    return norm, TokenNormalisation.fit(tokens)


def dataset_inputs(features: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Packed rows from a dataset's ``features`` (n, 20) and ``obstacles`` (n, K, 6 ``min``/``max``)."""
    return pack(np.asarray(features, float)[:, :NUM_POSE], boxes_from_corners(obstacles))
