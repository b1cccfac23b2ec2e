"""Where a plan's own (non-OSQP) time goes: the issue-2 N = 100 set, timed per component.

Issue 2's bar asks for >= 85 % of plan wall time inside OSQP. This script solves the 400 seeded
problems of ``bench/results/solver_head_n100.json`` (the cold start, default solver, and with the
equality start off in the same run) and splits each plan's time outside OSQP into the parts that
matter, by timing those calls (wrappers, no profiler, so the split adds microseconds, not the
profiler's 20 %):

* ``equality_start``: the first QP's equality-constrained start (``qp.ConvexSubproblem``);
* ``estimate_duals``: the multiplier estimates of the first QP (where no equality start) and of
  each restart after an accepted step;
* ``linearize``: true map and Jacobians of each new reference (``dynamics.discretize``) plus the
  keep-out linearisation;
* ``true_map``: the RK4 map of each candidate, for the model-accuracy ratio;
* ``check``: the independent feasibility check of the converged iterate;
* ``subproblem_setup``: building the QP's values and bounds (the OSQP setup itself is OSQP time);
* ``other``: the rest (GuSTO's bookkeeping, guess, value updates, keep-out violations).

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python bench/own_time.py -o bench/results/own_time_n100.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from collections import defaultdict
from pathlib import Path

from planner_scp import gusto, qp
from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.sampler import sample_problem

HERE = Path(__file__).resolve().parent
PARTS = ("equality_start", "estimate_duals", "linearize", "true_map", "check", "subproblem_setup", "other")
_spent: dict[str, float] = defaultdict(float)


def _timed(name: str, fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            _spent[name] += time.perf_counter() - t0
    return wrapper


def _instrument() -> None:
    qp.ConvexSubproblem.equality_start = _timed("equality_start", qp.ConvexSubproblem.equality_start)
    qp.ConvexSubproblem.estimate_duals = _timed("estimate_duals", qp.ConvexSubproblem.estimate_duals)
    gusto._linearize = _timed("linearize", gusto._linearize)
    gusto.rk4_step = _timed("true_map", gusto.rk4_step)
    gusto.check = _timed("check", gusto.check)
    init = qp.ConvexSubproblem.__init__

    def setup(self, *args, **kwargs):
        t0 = time.perf_counter()
        init(self, *args, **kwargs)
        _spent["subproblem_setup"] += time.perf_counter() - t0 - self.osqp_time_s  # OSQP's setup is OSQP time
    qp.ConvexSubproblem.__init__ = setup


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stored", type=Path, default=HERE / "results" / "solver_head_n100.json")
    ap.add_argument("--limit", type=int, default=0, help="first N rows only (0: all)")
    ap.add_argument("-o", "--output", type=Path, default=HERE / "results" / "own_time_n100.json")
    a = ap.parse_args()
    stored = json.loads(a.stored.read_text())
    seed = stored["meta"].get("seed", 2)
    rows = stored["rows"][: a.limit or None]
    _instrument()
    variants = {"default": GustoConfig(), "equality_start_off": GustoConfig(equality_start=False)}
    totals = {name: defaultdict(float) for name in variants}
    for row in rows:
        problem = sample_problem(row["env"], row["category"], seed, row["index"], row["N"]).problem
        for name, cfg in variants.items():
            _spent.clear()
            res = plan(problem, cfg)
            t = totals[name]
            t["plans"] += 1
            t["wall"] += res.solve_time_s
            t["osqp"] += res.qp_time_s
            t["qp_iterations"] += res.qp_iterations
            for part in PARTS[:-1]:
                t[part] += _spent[part]
            t["other"] += res.solve_time_s - res.qp_time_s - sum(_spent[p] for p in PARTS[:-1])
    summary = {}
    for name, t in totals.items():
        n = t["plans"]
        own = t["wall"] - t["osqp"]
        summary[name] = {"plans": int(n), "mean_wall_ms": 1e3 * t["wall"] / n, "mean_osqp_ms": 1e3 * t["osqp"] / n,
                         "mean_own_ms": 1e3 * own / n, "osqp_share": t["osqp"] / t["wall"],
                         "mean_qp_iterations": t["qp_iterations"] / n,
                         "own_ms_per_plan": {p: 1e3 * t[p] / n for p in PARTS}}
    print("| part (ms per plan) | " + " | ".join(summary) + " |")
    print("|---|" + "---|" * len(summary))
    for key in ("mean_wall_ms", "mean_osqp_ms", "mean_own_ms"):
        print(f"| {key} | " + " | ".join(f"{s[key]:.1f}" for s in summary.values()) + " |")
    for p in PARTS:
        print(f"| {p} | " + " | ".join(f"{s['own_ms_per_plan'][p]:.1f}" for s in summary.values()) + " |")
    print("| OSQP share | " + " | ".join(f"{s['osqp_share']:.1%}" for s in summary.values()) + " |")
    print("| mean QP iterations | " + " | ".join(f"{s['mean_qp_iterations']:.0f}" for s in summary.values()) + " |")
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=HERE,
                            check=False).stdout.strip()
    a.output.parent.mkdir(parents=True, exist_ok=True)
    a.output.write_text(json.dumps({"commit": commit, "problems": len(rows), "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
