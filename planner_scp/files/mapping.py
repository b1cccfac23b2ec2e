"""The top-level mapping of a YAML or JSON file, with one-line errors naming the file and field."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from planner_scp.core.errors import ProblemError
from planner_scp.files.yaml_load import safe_load


def read_mapping(path: str | Path, field_name: str) -> Mapping[str, Any]:
    """The top-level mapping of a YAML or JSON file; ProblemError(field_name) if unreadable,
    not UTF-8, malformed or not a mapping. Problem, environment, zone and mission files use it."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ProblemError(field_name, f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ProblemError(field_name, f"{path} is not a UTF-8 text file") from None
    try:
        if Path(path).suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = safe_load(text)
    except Exception as exc:  # noqa: BLE001 - malformed YAML/JSON: report the parser's message
        raise ProblemError(field_name, f"{path} is not valid {'JSON' if str(path).endswith('.json') else 'YAML'}: "
                           f"{str(exc).splitlines()[0]}") from None
    if not isinstance(data, Mapping):
        raise ProblemError(field_name, f"{path} must contain a mapping at top level")
    _check_keys(data, field_name, path)
    return data


def _check_keys(node: Any, where: str, path: str | Path) -> None:
    """Every mapping key in the file is a string (YAML also allows null, numbers, lists: ``? : 1``)."""
    if isinstance(node, Mapping):
        for key, value in node.items():
            if not isinstance(key, str):
                raise ProblemError(where, f"{path}: key {key!r} is not a string")
            _check_keys(value, f"{where}.{key}", path)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _check_keys(value, f"{where}[{i}]", path)
