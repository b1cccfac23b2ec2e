"""Re-solve the issue-2 N = 100 benchmark set with the current solver; compare with the stored run.

``bench/results/solver_head_n100.json`` holds GuSTO (zero-dual first QP, as flown) and CasADi+IPOPT
on 400 seeded problems. This script re-solves the GuSTO side with the dual warm start of
``qp.ConvexSubproblem.estimate_duals`` (``duals``, the default; ``equality`` adds the experimental
equality-constrained start) and with both dual flags off (the stored configuration, re-measured in
the same run so that times compare), and reports solved share, independent-check pass, QP
iterations, OSQP time share and the cost against the stored IPOPT solutions on the pairs the stored
run found in the same homotopy (trajectories are not stored).

    nice -n 10 .venv/bin/python bench/solver_dual_recheck.py -o bench/results/solver_dual_recheck.json

The first QP's equality-constrained start (``GustoConfig.equality_start``, off by default) against
the default:

    nice -n 10 .venv/bin/python bench/solver_dual_recheck.py --variants duals,equality \
        -o bench/results/solver_equality_start.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

from planner_scp.feasibility import check
from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.sampler import sample_problem

HERE = Path(__file__).resolve().parent
VARIANTS = {"duals": GustoConfig(equality_start=False), "flight": GustoConfig(dual_warm_start=False, dual_restart=False),
            "equality": GustoConfig(equality_start=True)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stored", type=Path, default=HERE / "results" / "solver_head_n100.json")
    ap.add_argument("-o", "--output", type=Path, default=HERE / "results" / "solver_dual_recheck.json")
    ap.add_argument("--limit", type=int, default=0, help="first N rows only (0: all)")
    ap.add_argument("--variants", default="duals,flight", help=f"comma-separated, of {', '.join(VARIANTS)}")
    a = ap.parse_args()
    variants = {name: VARIANTS[name] for name in a.variants.split(",")}
    stored = json.loads(a.stored.read_text())
    meta = stored["meta"]
    seed = meta.get("seed", 2)
    rows = stored["rows"][: a.limit or None]
    out = []
    t0 = time.time()
    for i, row in enumerate(rows):
        problem = sample_problem(row["env"], row["category"], seed, row["index"], row["N"]).problem
        rec = {"id": row["id"], "env": row["env"], "category": row["category"], "ipopt": row["ipopt"]}
        for name, cfg in variants.items():
            res = plan(problem, cfg)
            ok = res.solved and check(problem, res.trajectory).feasible
            rec[name] = {"solved": bool(ok), "cost": res.cost, "qp_iterations": res.qp_iterations,
                         "scp_iterations": res.scp_iterations, "solve_time_s": res.solve_time_s,
                         "qp_time_s": res.qp_time_s}
        rec["stored_same_homotopy"] = bool(row.get("comparison", {}).get("same_homotopy"))
        out.append(rec)
        if (i + 1) % 50 == 0:
            print(f"{i + 1}/{len(rows)} {time.time() - t0:.0f} s", flush=True)
    summary = {}
    for name in variants:
        solved = np.array([r[name]["solved"] for r in out])
        feasible = np.array([r["ipopt"].get("feasible", False) or r[name]["solved"] for r in out])
        # trajectories are not stored, so the pairs are those the stored run found in one homotopy
        pairs = [(r[name]["cost"], r["ipopt"]["cost"]) for r in out if r[name]["solved"] and r["stored_same_homotopy"]]
        rel = np.array([g / i - 1 for g, i in pairs])
        summary[name] = {"problems": len(out), "solved_and_checked": int(solved.sum()), "feasible": int(feasible.sum()),
                         "mean_qp_iterations": float(np.mean([r[name]["qp_iterations"] for r in out])),
                         "mean_scp_iterations": float(np.mean([r[name]["scp_iterations"] for r in out])),
                         "mean_solve_time_s": float(np.mean([r[name]["solve_time_s"] for r in out])),
                         "osqp_share": float(sum(r[name]["qp_time_s"] for r in out) / sum(r[name]["solve_time_s"] for r in out)),
                         "cost_vs_ipopt_pairs": len(pairs),
                         "cost_vs_ipopt_within_2pct": int(np.sum(rel <= 0.02)),
                         "cost_vs_ipopt_median": float(np.median(rel)) if rel.size else None,
                         "cost_vs_ipopt_max": float(rel.max()) if rel.size else None}
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=HERE,
                            check=False).stdout.strip()
    a.output.write_text(json.dumps({"commit": commit, "stored": str(a.stored.name), "summary": summary, "rows": out},
                                   indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
