"""Keep-in / keep-out zones the choreographer validates against and publishes on mob/mapper/zones.

Zone files (``zones_file``; format: :mod:`planner_scp.files.zones`) hold Astrobee's static zones: the
keep-in union and keep-out boxes. Without one, the environment's shipped zone file
(``config/zones/<environment>.yaml``: on the ISS Astrobee's 26 keep-in boxes and the 4 JEM
keep-outs) is used, else the environment's keep-in box. Virtual obstacles come on top
(:meth:`ZoneSet.with_obstacles`), given as a flat list of numbers ``[xmin, ymin, zmin, xmax, ymax,
zmax, ...]`` (the choreographer's ``keepout_boxes`` parameter: missions, tests), and so do hazards
reported on ``mob/mapper/hazard``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.files.environment import load_environment
from planner_scp.files.zones import ZoneFile, load_zone_file, zones_for


@dataclass(frozen=True)
class ZoneSet:
    """Named keep-in and keep-out boxes (the static zones) and virtual obstacles."""

    keep_in: tuple[Box, ...]
    keep_out: tuple[Box, ...]
    keep_in_names: tuple[str, ...] = ()
    keep_out_names: tuple[str, ...] = ()
    obstacles: tuple[Box, ...] = ()
    obstacle_names: tuple[str, ...] = ()

    def with_obstacles(self, boxes: Sequence[Box], names: Sequence[str] | None = None) -> ZoneSet:
        """These zones plus virtual obstacles (avoided like keep-outs; published in namespace ``obstacle``)."""
        names = list(names) if names is not None else [f"keepout_{len(self.obstacles) + i}" for i in range(len(boxes))]
        return ZoneSet(self.keep_in, self.keep_out, self.keep_in_names, self.keep_out_names,
                       self.obstacles + tuple(boxes), self.obstacle_names + tuple(names))

    def with_keep_outs(self, boxes: Sequence[Box], names: Sequence[str] | None = None) -> ZoneSet:
        """These zones plus static keep-out boxes."""
        names = list(names) if names is not None else [f"keepout_{len(self.keep_out) + i}" for i in range(len(boxes))]
        return ZoneSet(self.keep_in, self.keep_out + tuple(boxes), self.keep_in_names,
                       self.keep_out_names + tuple(names), self.obstacles, self.obstacle_names)

    @property
    def all_keep_outs(self) -> tuple[Box, ...]:
        """Keep-out boxes and obstacles: everything the robot must stay away from."""
        return self.keep_out + self.obstacles

    @property
    def all_keep_out_names(self) -> tuple[str, ...]:
        return self.keep_out_names + self.obstacle_names


def _from_file(f: ZoneFile) -> ZoneSet:
    return ZoneSet(f.keep_in, f.keep_out, f.keep_in_names, f.keep_out_names)


def default_zones(environment: str) -> ZoneSet:
    """The environment's zones: its shipped zone file, else its keep-in box alone."""
    return _from_file(zones_for(load_environment(environment)))


def load_zones(path: str | Path) -> ZoneSet:
    """Zones from a YAML zone file; ProblemError names a bad entry."""
    return _from_file(load_zone_file(path))


def boxes_from_flat(values: Sequence[float], name: str = "keepout_boxes") -> list[Box]:
    """Boxes from ``[xmin, ymin, zmin, xmax, ymax, zmax, ...]`` (corners in any order)."""
    values = list(values)
    if len(values) % 6:
        raise ProblemError(name, f"expected a multiple of 6 numbers (xmin ymin zmin xmax ymax zmax per box), "
                           f"got {len(values)}")
    return [Box.from_corners(values[i:i + 3], values[i + 3:i + 6], f"{name}[{i // 6}]")
            for i in range(0, len(values), 6)]
