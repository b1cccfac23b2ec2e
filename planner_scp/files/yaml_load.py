"""YAML reading for problem, environment, zone and mission files and ``--set NAME=VALUE``.

PyYAML follows YAML 1.1, where a float needs a dot: ``1e-3`` loads as the *string* "1e-3",
which a user writing a tolerance then sees rejected as "expected a number". YAML 1.2 (and
ROS 2's parameter files) read it as a float; :func:`safe_load` does too.
"""

from __future__ import annotations

import argparse
import re
from typing import Any

import yaml


class _Loader(yaml.SafeLoader):
    """SafeLoader whose float resolver accepts exponents without a dot (``1e-3``, ``5E+2``)."""


_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.VERBOSE)

# replace (not add to) the float resolver, so that the new pattern is tried in the same place
_Loader.yaml_implicit_resolvers = {
    key: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:float"]
    for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def safe_load(text: str) -> Any:
    """``yaml.safe_load`` with YAML 1.2 floats."""
    return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader


def parse_assignment(text: str) -> tuple[str, Any]:
    """A ``--set NAME=VALUE`` argument -> ``(NAME, VALUE read as YAML)`` (an argparse ``type``)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got '{text}'")
    key, value = text.split("=", 1)
    return key.strip(), safe_load(value)
