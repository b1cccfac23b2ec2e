"""Warm-start model files, any architecture: ``PREFIX.pt`` (the state_dict) and ``PREFIX.json`` (the sidecar).

The weights are loaded with ``torch.load(weights_only=True)``, so loading never runs pickled code; the
sidecar records the format, the weights file and its SHA-256, which reading checks.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch
from torch import nn

from planner_scp.core.atomic import atomic_open

FORMAT = "planner_scp.warm_start_model/1"


def model_paths(path: str | Path) -> tuple[Path, Path]:
    """``(PREFIX.pt, PREFIX.json)`` of a prefix or of either file."""
    path = Path(path)
    prefix = path.with_suffix("") if path.suffix in (".pt", ".json") else path
    return prefix.with_suffix(".pt"), prefix.with_suffix(".json")


def write_model_files(prefix: str | Path, net: nn.Module, meta: dict[str, Any]) -> tuple[Path, Path, dict[str, Any]]:
    """Write ``net``'s state_dict and the sidecar ``meta`` (plus format, file name and weights hash)
    atomically; returns both paths and the sidecar as written. Any architecture."""
    pt, js = model_paths(prefix)
    pt.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().clone().contiguous() for k, v in net.state_dict().items()}
    with atomic_open(pt, "wb") as fh:
        torch.save(state, fh)
    meta = {**meta, "format": FORMAT, "weights_file": pt.name,
            "weights_sha256": hashlib.sha256(pt.read_bytes()).hexdigest()}
    with atomic_open(js, "wb") as fh:
        fh.write(json.dumps(meta, indent=1, sort_keys=True).encode())
    return pt, js, meta


def read_model_files(path: str | Path, check_hash: bool = True) -> tuple[dict[str, Any], Path, Path]:
    """``(sidecar, PREFIX.pt, PREFIX.json)``: the sidecar must be this format and, with
    ``check_hash``, the weights must match its hash. Any architecture."""
    pt, js = model_paths(path)
    meta = json.loads(js.read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{js}: not a warm-start model sidecar (format {meta.get('format')!r}, expected {FORMAT})")
    if check_hash and meta.get("weights_sha256") and hashlib.sha256(pt.read_bytes()).hexdigest() != meta["weights_sha256"]:
        raise ValueError(f"{pt} does not match its sidecar {js.name} (weights hash differs)")
    return meta, pt, js
