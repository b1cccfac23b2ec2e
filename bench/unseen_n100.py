"""Unseen problem files at their default N = 100 (issue 19): the learned warm start against the cold start.

Problems: ``bench/problems/unseen_n100/`` (ISS; 12 rotations ``rot_*``, 12 with one training-size box
across the middle of the straight line ``box_*``), written once from a seed no other set uses. Each is
solved as ``planner-scp solve FILE`` solves it (the default ``GustoConfig``) from ``cold``, ``nn`` and
``auto``; ten of them (five of each kind) are then re-solved from their own solution file (written and
read back as ``--initial-guess SOLUTION.json`` does).

Headline figures: the reduction of mean QP iterations nn vs cold per kind (bar: >= 60 % on rotations,
>= 50 % on boxes, both solved everywhere, mean cost within 1 %), and the round trip (bar: <= 2 SCP
iterations and <= max(10 % of cold, 150) QP iterations). Results: ``bench/results/unseen_n100.json``::

    nice -n 5 env PYTHONPATH=. .venv/bin/python bench/unseen_n100.py
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))

from planner_scp.files.problem_file import load_problem
from planner_scp.files.solution import load_trajectory
from planner_scp.learning.runtime.warm_start import provider
from planner_scp.scp.gusto import plan

PROBLEMS = HERE / "problems" / "unseen_n100"
OUT = HERE / "results" / "unseen_n100.json"
STARTS = ("cold", "nn", "auto")
BAR = {"rot": 0.60, "box": 0.50}
BAR_COST = 0.01
ROUND_TRIPS = 5  # per kind


def run(problem, start) -> dict:
    res = plan(problem, initial_guess=provider(start) if start in ("nn", "auto") else start)
    return {"status": res.status.value, "solved": res.solved, "scp_iterations": res.scp_iterations,
            "qp_iterations": res.qp_iterations, "newton_steps": res.newton_steps, "cost": float(res.cost),
            "plan_time_s": res.solve_time_s, "initial_guess": res.initial_guess}, res


def summary(rows: list[dict]) -> dict:
    out = {}
    for kind, required in BAR.items():
        sel = [r for r in rows if r["kind"] == kind]
        cold = np.array([r["cold"]["qp_iterations"] for r in sel], float)
        k = {"problems": len(sel)}
        for start in STARTS:
            w = np.array([r[start]["qp_iterations"] for r in sel], float)
            costs = np.array([r[start]["cost"] / r["cold"]["cost"] - 1.0 for r in sel])
            k[start] = {"solved": int(sum(r[start]["solved"] for r in sel)),
                        "mean_qp_iterations": float(w.mean()), "mean_scp_iterations":
                            float(np.mean([r[start]["scp_iterations"] for r in sel])),
                        "qp_reduction_vs_cold": float(1.0 - w.mean() / cold.mean()),
                        "mean_cost_change": float(np.mean(costs)),
                        "mean_plan_time_s": float(np.mean([r[start]["plan_time_s"] for r in sel]))}
        nn = k["nn"]
        k["bar"] = {"required": required, "pass": bool(nn["qp_reduction_vs_cold"] >= required
                                                        and nn["solved"] == len(sel) and k["cold"]["solved"] == len(sel)
                                                        and abs(nn["mean_cost_change"]) <= BAR_COST)}
        out[kind] = k
    trips = [r["round_trip"] for r in rows if "round_trip" in r]
    out["round_trip"] = {"problems": len(trips), "pass": bool(trips and all(t["pass"] for t in trips)),
                         "max_scp_iterations": max((t["scp_iterations"] for t in trips), default=0),
                         "max_qp_iterations": max((t["qp_iterations"] for t in trips), default=0)}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", default=str(OUT))
    args = parser.parse_args(argv)
    files = sorted(PROBLEMS.glob("*.yaml"))
    plan(load_problem(files[0]), initial_guess=provider("auto"))  # warm-up (imports, model), not recorded
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=REPO,
                            check=False).stdout.strip()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for f in files:
            problem = load_problem(f)
            kind = f.stem.split("_")[0]
            row = {"problem": f.stem, "kind": kind, "num_knots": problem.num_knots}
            for start in STARTS:
                row[start], res = run(problem, start)
                if start == "cold":
                    cold_res = res
            if int(f.stem.split("_")[1]) <= ROUND_TRIPS and cold_res.solved:
                path = Path(tmp) / f"{f.stem}.json"
                cold_res.save(path)
                again = plan(problem, initial_guess=load_trajectory(path))
                limit = max(0.1 * cold_res.qp_iterations, 150)
                row["round_trip"] = {"solved": again.solved, "scp_iterations": again.scp_iterations,
                                     "qp_iterations": again.qp_iterations, "qp_limit": limit,
                                     "pass": bool(again.solved and again.scp_iterations <= 2
                                                  and again.qp_iterations <= limit)}
            rows.append(row)
            print(f"{f.stem}: " + ", ".join(f"{s} {row[s]['scp_iterations']}/{row[s]['qp_iterations']}"
                                            for s in STARTS)
                  + (f", round trip {row['round_trip']['scp_iterations']}/{row['round_trip']['qp_iterations']}"
                     if "round_trip" in row else ""), flush=True)
    doc = {"meta": {"commit": commit}, "rows": rows, "summary": summary(rows)}
    Path(args.out).write_text(json.dumps(doc, indent=1))
    s = doc["summary"]
    for kind in BAR:
        print(f"{kind}: " + "; ".join(f"{st} {s[kind][st]['mean_qp_iterations']:.0f} QP it "
                                      f"({s[kind][st]['qp_reduction_vs_cold']:+.0%}), solved {s[kind][st]['solved']}"
                                      for st in STARTS) + f" -> bar {'pass' if s[kind]['bar']['pass'] else 'FAIL'}")
    print(f"round trip: {s['round_trip']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
