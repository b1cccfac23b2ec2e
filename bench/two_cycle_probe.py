"""What GuSTO's 2-cycle guard (``GustoConfig.osqp_eps_min``) changes, on the validation seed.

With OSQP at eps 1e-4 the accepted iterates can alternate between two points until the SCP cap
(:func:`planner_scp.gusto._is_two_cycle`); the guard then divides OSQP's eps by 10, down to
``osqp_eps_min``. This script solves the four harder ISS sets (validation seed 2000, N = 40) with
cold and ``auto``, once with the guard (default, 1e-6) and once without it (``osqp_eps_min`` equal
to the eps: never tightens), and reports per set how many plans converge and the paired
never-worse count of issue 6 (auto more than 5 % more QP iterations than cold, or failed where cold
solved). Not a package change.

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python bench/two_cycle_probe.py --per-set 40 \
        -o bench/results/two_cycle_probe.json
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.evaluate import AUTO_WORSE_MARGIN
from planner_scp.learning.sampler import HARD_CATEGORIES, HARD_ENVIRONMENT, sample_problem

SEED = 2000
ARMS = {"guard": GustoConfig(), "no_guard": GustoConfig(osqp_eps_min=GustoConfig().osqp_eps_abs)}


def _solve(spec: tuple[str, int, str, str, int]) -> tuple[tuple[str, int, str, str], dict]:
    category, index, guess, arm, num_knots = spec
    problem = sample_problem(HARD_ENVIRONMENT, category, SEED, index, num_knots).problem
    res = plan(problem, ARMS[arm], initial_guess=guess)
    return (category, index, guess, arm), {"solved": res.solved, "qp": res.qp_iterations, "scp": res.scp_iterations,
                                           "cost": res.cost, "kind": res.initial_guess}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-set", type=int, default=40)
    ap.add_argument("--num-knots", type=int, default=40)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-o", "--output", type=Path, default=Path("bench/results/two_cycle_probe.json"))
    args = ap.parse_args()
    specs = [(c, i, g, a, args.num_knots) for c in HARD_CATEGORIES for i in range(args.per_set)
             for g in ("cold", "auto") for a in ARMS]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = dict(pool.map(_solve, specs, chunksize=4))
    summary = {}
    for c in HARD_CATEGORIES:
        row = {}
        for a in ARMS:
            pairs = [(runs[(c, i, "cold", a)], runs[(c, i, "auto", a)]) for i in range(args.per_set)]
            paired = [(cold, auto) for cold, auto in pairs if cold["solved"]]
            row[a] = {"cold_solved": sum(cold["solved"] for cold, _ in pairs),
                      "auto_solved": sum(auto["solved"] for _, auto in pairs),
                      "paired": len(paired),
                      "auto_worse_5pct": sum(1 for cold, auto in paired
                                             if not auto["solved"] or auto["qp"] > (1 + AUTO_WORSE_MARGIN) * cold["qp"])}
        row["changed"] = [f"{g} #{i}: {runs[(c, i, g, 'no_guard')]['scp']} SCP / {runs[(c, i, g, 'no_guard')]['qp']} QP "
                          f"({'solved' if runs[(c, i, g, 'no_guard')]['solved'] else 'not solved'}) -> "
                          f"{runs[(c, i, g, 'guard')]['scp']} / {runs[(c, i, g, 'guard')]['qp']} "
                          f"({'solved' if runs[(c, i, g, 'guard')]['solved'] else 'not solved'})"
                          for i in range(args.per_set) for g in ("cold", "auto")
                          if runs[(c, i, g, "guard")]["qp"] != runs[(c, i, g, "no_guard")]["qp"]]
        summary[f"{HARD_ENVIRONMENT}/{c}"] = row
        print(f"{c}: " + "; ".join(f"{a}: cold {row[a]['cold_solved']}, auto {row[a]['auto_solved']} solved, "
                                   f"auto worse {row[a]['auto_worse_5pct']}/{row[a]['paired']}" for a in ARMS)
              + f"; changed: {row['changed']}", flush=True)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps({"seed": SEED, "num_knots": args.num_knots, "per_set": args.per_set,
                                       "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
