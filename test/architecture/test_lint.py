"""The one lint configuration (ruff.toml: ruff's default rules, 120-character lines) over the packages, the launch
files, setup.py, the tests and the benchmarks (``make lint`` runs this), as ament packages run their linter as a
test."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: what is checked; how: ruff.toml
RUFF_ARGS = ("check", "planner_scp", "choreographer_sim", "launch", "setup.py", "test", "bench")


def test_ruff_is_clean():
    proc = subprocess.run([sys.executable, "-m", "ruff", *RUFF_ARGS], capture_output=True, text=True, cwd=ROOT,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_configuration_is_the_repository_one():
    assert "line-length = 120" in (ROOT / "ruff.toml").read_text()
