"""Zone files: Astrobee's keep-in and keep-out boxes, for the choreographer's validation and the planner.

A zone file is YAML (or JSON)::

    keepin:
      - {name: jem_main, min: [9.8595, -9.2365, 3.7831], max: [11.9950, -2.7532, 5.9180]}
    keepout:
      - {name: rack, min: [10.5, -7.0, 4.5], max: [11.0, -6.5, 5.0]}   # corners in any order

The keep-in is the union of the keep-in boxes; a keep-out box must not be entered. Shipped:
``config/zones/iss.yaml`` (Astrobee's 26 ISS keep-in boxes and the 4 JEM keep-outs) and
``granite.yaml``; :func:`environment_zones_path` finds an environment's own file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box, Environment
from planner_scp.files.mapping import read_mapping


@dataclass(frozen=True)
class ZoneFile:
    """The named boxes of one zone file."""

    keep_in: tuple[Box, ...]
    keep_out: tuple[Box, ...]
    keep_in_names: tuple[str, ...]
    keep_out_names: tuple[str, ...]


def _boxes(items: Any, kind: str, source: str) -> tuple[list[Box], list[str]]:
    if items is None:
        return [], []
    if not isinstance(items, Sequence) or isinstance(items, (str, bytes)):
        raise ProblemError(f"{source}.{kind}", "expected a list of {name, min: [x, y, z], max: [x, y, z]}")
    boxes, names = [], []
    for i, item in enumerate(items):
        if not isinstance(item, Mapping) or "min" not in item or "max" not in item:
            raise ProblemError(f"{source}.{kind}[{i}]", "expected {name, min: [x, y, z], max: [x, y, z]}")
        boxes.append(Box.from_corners(item["min"], item["max"], f"{source}.{kind}[{i}]"))
        names.append(str(item.get("name", f"{kind}_{i}")))
    return boxes, names


def load_zone_file(path: str | Path) -> ZoneFile:
    """The zones of a YAML/JSON zone file; ProblemError names a bad entry."""
    path = Path(path)
    data = read_mapping(path, "zones_file")
    unknown = set(data) - {"keepin", "keepout"}
    if unknown:
        raise ProblemError(f"{path.name}.{min(unknown)}", "unknown key (known: keepin, keepout)")
    keep_in, in_names = _boxes(data.get("keepin"), "keepin", path.name)
    keep_out, out_names = _boxes(data.get("keepout"), "keepout", path.name)
    if not keep_in:
        raise ProblemError(f"{path.name}.keepin", "at least one keep-in zone is required")
    return ZoneFile(tuple(keep_in), tuple(keep_out), tuple(in_names), tuple(out_names))


def environment_zones_path(environment: Environment) -> Path | None:
    """The shipped zone file of an environment (``config/zones/<name>.yaml``), None when it has none."""
    from planner_scp.files.resources import config_dir

    try:
        path = config_dir() / "zones" / f"{environment.name}.yaml"
    except FileNotFoundError:
        return None
    return path if path.is_file() else None


def zones_for(environment: Environment, zones_file: str | Path = "") -> ZoneFile:
    """``zones_file`` when given, else the environment's shipped zone file, else its keep-in box alone."""
    if zones_file:
        return load_zone_file(zones_file)
    path = environment_zones_path(environment)
    if path is not None:
        return load_zone_file(path)
    return ZoneFile((environment.keep_in,), (), (f"{environment.name}_keepin",), ())
