"""package.xml declares what the code imports, no more, no less (ament's dependency metadata for a ROS user)."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

pytestmark = pytest.mark.colcon

ROOT = Path(__file__).resolve().parents[2]
LOCAL = {"planner_scp", "choreographer_sim"}
#: import name -> rosdep key (ROS packages are their own key)
PYTHON_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml", "osqp": "python3-osqp-pip", "qdldl": "python3-qdldl-pip",
               "mcap": "python3-mcap-pip", "rosbags": "python3-rosbags-pip", "torch": "python3-torch-pip",
               "threadpoolctl": "python3-threadpoolctl",
               "tqdm": "python3-tqdm", "joblib": "python3-joblib", "dask": "python3-dask-pip",
               "matplotlib": "python3-matplotlib", "pytest": "python3-pytest", "hypothesis": "python3-hypothesis"}


def imports(*folders: str) -> set[str]:
    """Top-level modules imported anywhere under ``folders`` (function-level imports too), stdlib excluded."""
    out: set[str] = set()
    for folder in folders:
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    out |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    out.add(node.module.split(".")[0])
    return out - set(sys.stdlib_module_names) - LOCAL


def keys(names: set[str]) -> set[str]:
    return {PYTHON_KEYS.get(n, n) for n in names}


def declared(tag: str) -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {e.text.strip() for e in root.iter(tag)}


def test_exec_depends_match_the_imports_of_the_package_and_its_launch_files():
    used = keys(imports("planner_scp", "choreographer_sim", "launch"))
    assert declared("exec_depend") == used, {"missing": used - declared("exec_depend"),
                                             "unused": declared("exec_depend") - used}


def test_test_depends_match_what_only_the_tests_import():
    local_tests = {p.stem for p in (ROOT / "test").rglob("*.py")}
    used = keys(imports("test") - local_tests) - declared("exec_depend")
    assert declared("test_depend") == used, {"missing": used - declared("test_depend"),
                                             "unused": declared("test_depend") - used}


def test_license_file_matches_package_xml():
    assert declared("license") == {"Apache-2.0"}
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
