"""Solution files (JSON, written by :meth:`planner_scp.core.result.PlanResult.save`): reading them back,
as data or as a trajectory to start another plan from."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from planner_scp.core.errors import ProblemError
from planner_scp.core.trajectory import Trajectory


def load_solution(path: str | Path) -> dict[str, Any]:
    """Read a solution file; the trajectory comes back as numpy arrays under ``t``, ``x``, ``u``."""
    data = json.loads(Path(path).read_text())
    for key in ("t", "x", "u"):
        data[key] = np.asarray(data.get(key, []), dtype=float)
    return data


def load_trajectory(path: str | Path) -> Trajectory:
    """The trajectory of a solution file, for ``plan(..., initial_guess=...)`` (any N and horizon: the
    guess path resamples it onto the problem's grid). Raises ProblemError naming what is wrong."""
    field = f"initial_guess ({path})"
    try:
        data = load_solution(path)
    except OSError as exc:
        raise ProblemError(field, f"cannot read the solution file: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProblemError(field, f"not a JSON solution file: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ProblemError(field, f"t, x and u must be numeric arrays: {exc}") from None
    t, x, u = data["t"], data["x"], data["u"]
    n = t.shape[0] - 1 if t.ndim == 1 else -1
    if n < 1 or x.shape != (n + 1, 13) or u.shape != (n, 6):
        raise ProblemError(field, f"needs t [N+1], x [N+1][13] and u [N][6]; got t {t.shape}, x {x.shape}, u {u.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
        raise ProblemError(field, "the trajectory contains NaN or infinite values")
    if abs(t[0]) > 1e-9 or np.any(np.diff(t) <= 0):
        raise ProblemError(field, "t must start at 0 and increase")
    return Trajectory(t=t, x=x, u=u)
