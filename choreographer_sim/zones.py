"""Keep-in / keep-out zones the choreographer validates against and publishes on mob/mapper/zones.

A zone file is YAML::

    keepin:
      - {name: jem, min: [9.536, -11.637, 3.751], max: [12.336, -2.753, 5.951]}
    keepout:
      - {name: rack, min: [10.5, -7.0, 4.5], max: [11.0, -6.5, 5.0]}   # corners in any order

Without a zone file the environment's keep-in box is the only zone. Extra keep-outs can also be
given as a flat list of numbers ``[xmin, ymin, zmin, xmax, ymax, zmax, ...]`` (the choreographer's
``keepout_boxes`` parameter), which is handy for tests and missions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.files.environment import load_environment
from planner_scp.files.mapping import read_mapping


@dataclass(frozen=True)
class ZoneSet:
    """Named keep-in and keep-out boxes."""

    keep_in: tuple[Box, ...]
    keep_out: tuple[Box, ...]
    keep_in_names: tuple[str, ...] = ()
    keep_out_names: tuple[str, ...] = ()

    def with_keep_outs(self, boxes: Sequence[Box], names: Sequence[str] | None = None) -> ZoneSet:
        """These zones plus extra keep-out boxes."""
        names = list(names) if names is not None else [f"keepout_{len(self.keep_out) + i}" for i in range(len(boxes))]
        return ZoneSet(self.keep_in, self.keep_out + tuple(boxes), self.keep_in_names,
                       self.keep_out_names + tuple(names))


def default_zones(environment: str) -> ZoneSet:
    """The environment's keep-in box, no keep-outs."""
    env = load_environment(environment)
    return ZoneSet((env.keep_in,), (), (f"{env.name}_keepin",), ())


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


def load_zones(path: str | Path) -> ZoneSet:
    """Zones from a YAML zone file (see the module docstring); ProblemError names a bad entry."""
    path = Path(path)
    data = read_mapping(path, "zones_file")
    unknown = set(data) - {"keepin", "keepout"}
    if unknown:
        raise ProblemError(f"{path.name}.{min(unknown)}", "unknown key (known: keepin, keepout)")
    keep_in, in_names = _boxes(data.get("keepin"), "keepin", path.name)
    keep_out, out_names = _boxes(data.get("keepout"), "keepout", path.name)
    if not keep_in:
        raise ProblemError(f"{path.name}.keepin", "at least one keep-in zone is required")
    return ZoneSet(tuple(keep_in), tuple(keep_out), tuple(in_names), tuple(out_names))


def boxes_from_flat(values: Sequence[float], name: str = "keepout_boxes") -> list[Box]:
    """Boxes from ``[xmin, ymin, zmin, xmax, ymax, zmax, ...]`` (corners in any order)."""
    values = list(values)
    if len(values) % 6:
        raise ProblemError(name, f"expected a multiple of 6 numbers (xmin ymin zmin xmax ymax zmax per box), "
                           f"got {len(values)}")
    return [Box.from_corners(values[i:i + 3], values[i + 3:i + 6], f"{name}[{i // 6}]")
            for i in range(0, len(values), 6)]
