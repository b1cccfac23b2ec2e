"""The core plans with torch and rclpy unimportable: the learned guesses are an optional room.

A child process installs a ``sys.meta_path`` finder that refuses ``torch`` and ``rclpy`` (as if they
were not installed), then plans shipped problem files cold and ``auto``. ``auto`` must simply go on
without the network's candidate, and asking for ``nn`` by name is an ordinary invalid-input result.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import importlib.abc, json, sys

BLOCKED = ("torch", "rclpy")
attempts = []


class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            attempts.append(name)
            raise ModuleNotFoundError(f"No module named {name!r} (blocked)", name=name)
        return None


sys.meta_path.insert(0, Blocker())

from planner_scp import load_problem, plan
from planner_scp.guesses.auto import candidates

out = {}
translation = load_problem("config/problems/iss_translation.yaml")
for kind in ("cold", "auto"):
    res = plan(translation, initial_guess=kind)
    out[kind] = [res.status.value, res.initial_guess, res.qp_iterations]
obstacle = load_problem("config/problems/iss_obstacle.yaml")
out["candidates"] = [k for k, _ in candidates(obstacle)]
res = plan(obstacle, initial_guess="auto")
out["auto_obstacle"] = [res.status.value, res.initial_guess]
res = plan(obstacle, initial_guess="nn")
out["nn"] = [res.status.value, res.message]
out["attempts"] = sorted({a.split(".")[0] for a in attempts})
out["loaded"] = sorted(m for m in ("torch", "rclpy") if m in sys.modules)
print(json.dumps(out))
"""


def test_core_plans_cold_and_auto_without_torch_and_rclpy():
    proc = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, cwd=ROOT, timeout=300,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["cold"][:2] == ["solved", "cold"]
    assert out["auto"][0] == "solved" and out["auto"][1].startswith("auto:")
    assert out["candidates"][:2] == ["cold", "geometric"] and "nn" not in out["candidates"]
    assert out["auto_obstacle"][0] == "solved" and out["auto_obstacle"][1] in ("auto:cold", "auto:geometric",
                                                                                "auto:pushed")
    assert out["nn"][0] == "invalid_input" and "unknown initial guess 'nn'" in out["nn"][1]
    assert out["attempts"] == ["torch"]  # the learning plugin was tried, and only it wanted torch
    assert out["loaded"] == []
