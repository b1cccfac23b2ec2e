"""The input error every layer raises, and the field checks that raise it.

A bad value raises :class:`ProblemError` naming the offending field (``goal.orientation``,
``solver.max_iterations``), so the CLI and the node can report it in one line.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner_scp.core.quaternion import normalize

#: Largest accepted deviation of a given quaternion's norm from 1 before it is rejected.
QUATERNION_NORM_TOLERANCE = 1e-3


class ProblemError(ValueError):
    """Invalid problem input; ``field`` names the offending entry (e.g. ``goal.orientation``)."""

    def __init__(self, field_name: str, message: str):
        self.field = field_name
        self.reason = message
        super().__init__(f"{field_name}: {message}")


def check_vector(value: Any, size: int, name: str) -> np.ndarray:
    """``value`` as a read-only float vector of ``size`` finite numbers."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ProblemError(name, f"expected {size} numbers, got {value!r}") from None
    if arr.size != size:
        raise ProblemError(name, f"expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(name, f"must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def check_positive(value: Any, name: str, allow_zero: bool = False) -> float:
    """``value`` as a positive (or, with ``allow_zero``, non-negative) finite float."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ProblemError(name, f"expected a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ProblemError(name, f"must be {'non-negative' if allow_zero else 'positive'} and finite, got {v}")
    return v


def check_unit_quaternion(value: Any, name: str) -> np.ndarray:
    """``value`` as a unit quaternion (normalised; its norm may be off by QUATERNION_NORM_TOLERANCE)."""
    q = check_vector(value, 4, name)
    with np.errstate(over="ignore"):
        norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ProblemError(name, f"quaternion [qx, qy, qz, qw] must have unit norm, got norm {norm:.6g}")
    q = normalize(q)
    q.setflags(write=False)
    return q
