"""The one lint configuration: ruff over the packages, the tests and the benchmarks (``make lint`` runs this)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the whole configuration: ruff's default rules at a 120-character line
RUFF_ARGS = ("check", "--line-length", "120", "planner_scp", "choreographer_sim", "test", "bench")


def test_ruff_is_clean():
    proc = subprocess.run([sys.executable, "-m", "ruff", *RUFF_ARGS], capture_output=True, text=True, cwd=ROOT,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
