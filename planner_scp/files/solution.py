"""Solution files (JSON, written by :meth:`planner_scp.core.result.PlanResult.save`): reading them back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def load_solution(path: str | Path) -> dict[str, Any]:
    """Read a solution file; the trajectory comes back as numpy arrays under ``t``, ``x``, ``u``."""
    data = json.loads(Path(path).read_text())
    for key in ("t", "x", "u"):
        data[key] = np.asarray(data.get(key, []), dtype=float)
    return data
