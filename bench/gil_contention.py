"""A plan beside a busy Python thread, at CPython's default GIL switch interval and at the node's.

In the one-process system (``planner-scp mission``) the planner's worker thread shares the GIL with
the simulator and the executors. A plan releases and re-takes the GIL hundreds of times (numpy
loops, SuperLU, OSQP calls); each re-take waits for the busy thread to drop the GIL, up to the
switch interval. This measures plan wall time for a few ISS problems at N = 60 alone and beside a
thread running pure-Python arithmetic, at the default 5 ms and at ``node.PLAN_SWITCH_INTERVAL_S``.

    OMP_NUM_THREADS=1 .venv/bin/python bench/gil_contention.py -o bench/results/gil_contention.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from planner_scp.files.problem_file import problem_from_dict
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan

HERE = Path(__file__).resolve().parent
GOALS = ([11.5, -6.5, 4.9], [10.4, -6.2, 5.2], [11.2, -8.8, 4.6])


def _problems() -> list:
    return [problem_from_dict({"environment": "iss", "num_knots": 60,
                               "start": {"position": [10.9, -7.5, 4.9], "orientation": [0, 0, 0, 1]},
                               "goal": {"position": goal, "orientation": [0, 0, 0.7071068, 0.7071068]}})
            for goal in GOALS]


def _plans(problems: list, config: GustoConfig, repeats: int) -> list[tuple[float, float]]:
    return [(r.solve_time_s, r.qp_time_s) for r in (plan(p, config) for p in problems * repeats)]


def _beside_busy_thread(problems: list, config: GustoConfig, repeats: int) -> list[tuple[float, float]]:
    stop = threading.Event()

    def busy() -> None:
        x = 0
        while not stop.is_set():
            for i in range(1000):
                x += i * i

    out: list = []
    spinner = threading.Thread(target=busy, daemon=True)
    spinner.start()
    worker = threading.Thread(target=lambda: out.extend(_plans(problems, config, repeats)))
    worker.start()
    worker.join()
    stop.set()
    spinner.join()
    return out


def main() -> None:
    from planner_scp.ros.node import PLAN_SWITCH_INTERVAL_S

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("-o", "--output", type=Path, default=HERE / "results" / "gil_contention.json")
    a = ap.parse_args()
    problems, config = _problems(), GustoConfig()
    _plans(problems, config, 1)  # imports and caches
    rows = {"alone": _plans(problems, config, a.repeats)}
    default = sys.getswitchinterval()
    for name, interval in (("busy_thread_default_interval", default), ("busy_thread_node_interval", PLAN_SWITCH_INTERVAL_S)):
        sys.setswitchinterval(interval)
        rows[name] = _beside_busy_thread(problems, config, a.repeats)
    sys.setswitchinterval(default)
    summary = {name: {"mean_plan_ms": 1e3 * float(np.mean([r[0] for r in v])),
                      "mean_osqp_ms": 1e3 * float(np.mean([r[1] for r in v]))} for name, v in rows.items()}
    summary["intervals_s"] = {"default": default, "node": PLAN_SWITCH_INTERVAL_S}
    for name, v in summary.items():
        print(name, v)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=HERE,
                            check=False).stdout.strip()
    a.output.parent.mkdir(parents=True, exist_ok=True)
    a.output.write_text(json.dumps({"commit": commit, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
