"""Where the shipped files live (environments, parameter files, missions, the trained model).

A source checkout, a pip install and a colcon install put ``config/`` in different places;
this module is the one place that knows them all.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # planner_scp/


def config_dir() -> Path:
    """The directory holding ``environments/``, ``missions/`` and the parameter files.

    Search order: ``$PLANNER_SCP_CONFIG``, the source tree next to the package, the install prefix
    the package itself lies in (``<prefix>/lib/pythonX.Y/site-packages/planner_scp`` ->
    ``<prefix>/share/planner_scp/config``: a colcon install), ``$AMENT_PREFIX_PATH`` prefixes,
    ``<sys.prefix>/share/planner_scp/config`` (a pip install).
    """
    candidates: list[Path] = []
    if os.environ.get("PLANNER_SCP_CONFIG"):
        candidates.append(Path(os.environ["PLANNER_SCP_CONFIG"]))
    candidates.append(PACKAGE_DIR.parent / "config")
    for parent in PACKAGE_DIR.parents:
        if parent.name == "lib":
            candidates.append(parent.parent / "share" / "planner_scp" / "config")
            break
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / "planner_scp" / "config")
    candidates.append(Path(sys.prefix) / "share" / "planner_scp" / "config")
    for path in candidates:
        if (path / "environments").is_dir():
            return path
    raise FileNotFoundError(
        "planner_scp config directory not found; set PLANNER_SCP_CONFIG (looked in "
        + ", ".join(str(p) for p in candidates)
        + ")"
    )


def models_dir() -> Path:
    """The directory of the trained models shipped inside the package."""
    return PACKAGE_DIR / "models"
