"""Where the equality start stops paying: cold and ``auto`` with it off and on, at several N.

At N = 40 and 100 the equality start (``GustoConfig.equality_start``) cuts the cold start's QP
iterations by half or more; at the flight's N = 800 it makes them worse (``bench/README.md``,
"Equality-constrained start"). This script measures the N in between on the validation seed
(2000): the sampler's four categories in both environments, ``--per-set`` problems each, every
problem solved four times (cold / auto, start off / on). It reports per N the pooled mean QP
iterations of each arm, the change the start makes, and the share of instances it makes more than
5 % worse. Not a package change.

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python bench/equality_start_by_n.py --num-knots 200 400 \
        --per-set 3 -o bench/results/equality_start_by_n.json
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.evaluate import AUTO_WORSE_MARGIN
from planner_scp.learning.sampler import CATEGORIES, sample_problem
from planner_scp.learning.warm_start import provider

SEED = 2000
ENVIRONMENTS = ("iss", "granite")


def _solve(spec: tuple[int, str, str, int, str, bool]) -> tuple[tuple, dict]:
    num_knots, env, category, index, guess, equality = spec
    problem = sample_problem(env, category, SEED, index, num_knots).problem
    res = plan(problem, GustoConfig(equality_start=equality),
               initial_guess=provider("auto", None) if guess == "auto" else "cold")
    return spec, {"solved": res.solved, "qp": res.qp_iterations, "scp": res.scp_iterations,
                  "time_s": res.solve_time_s, "osqp_s": res.qp_time_s, "first_qp_start": res.first_qp_start}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-knots", type=int, nargs="+", default=[200, 400])
    ap.add_argument("--per-set", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("-o", "--output", type=Path, default=Path("bench/results/equality_start_by_n.json"))
    args = ap.parse_args()
    specs = [(n, e, c, i, g, eq) for n in args.num_knots for e in ENVIRONMENTS for c in CATEGORIES
             for i in range(args.per_set) for g in ("cold", "auto") for eq in (False, True)]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = dict(pool.map(_solve, specs))
    summary = {}
    for n in args.num_knots:
        row = {}
        for g in ("cold", "auto"):
            keys = [(n, e, c, i, g) for e in ENVIRONMENTS for c in CATEGORIES for i in range(args.per_set)]
            pairs = [(runs[k + (False,)], runs[k + (True,)]) for k in keys]
            both = [(off, on) for off, on in pairs if off["solved"] and on["solved"]]
            off_qp = float(np.mean([off["qp"] for off, _ in both])) if both else float("nan")
            on_qp = float(np.mean([on["qp"] for _, on in both])) if both else float("nan")
            row[g] = {"paired": len(both), "solved_off": sum(off["solved"] for off, _ in pairs),
                      "solved_on": sum(on["solved"] for _, on in pairs), "qp_off": off_qp, "qp_on": on_qp,
                      "change": 1.0 - on_qp / off_qp if both else float("nan"),
                      "share_worse_5pct": (sum(1 for off, on in both if on["qp"] > (1 + AUTO_WORSE_MARGIN) * off["qp"]) / len(both)
                                           if both else float("nan")),
                      "time_off_s": float(np.mean([off["time_s"] for off, _ in both])) if both else float("nan"),
                      "time_on_s": float(np.mean([on["time_s"] for _, on in both])) if both else float("nan")}
            r = row[g]
            print(f"N={n} {g}: paired {r['paired']}, solved {r['solved_off']} -> {r['solved_on']}, QP {r['qp_off']:.0f} -> "
                  f"{r['qp_on']:.0f} ({r['change']:+.1%}), > 5 % worse {r['share_worse_5pct']:.0%}, "
                  f"plan {r['time_off_s']:.2f} -> {r['time_on_s']:.2f} s", flush=True)
        summary[str(n)] = row
    args.output.parent.mkdir(parents=True, exist_ok=True)
    rows = [{"num_knots": k[0], "environment": k[1], "category": k[2], "index": k[3], "guess": k[4],
             "equality_start": k[5], **v} for k, v in runs.items()]
    args.output.write_text(json.dumps({"seed": SEED, "per_set": args.per_set, "summary": summary, "rows": rows},
                                      indent=1))


if __name__ == "__main__":
    main()
