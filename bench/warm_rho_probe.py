"""Probe (issues 3 and 6): should a warm start also set OSQP's initial step size rho? Not a package change.

A first QP started near its solution converges fastest at a larger rho than the straight line's
(bench/README.md, "How much of ... is the solver's own noise"). This probe solves a *validation*
seed (2000; training used 1, the test sets 1000) with each arm ``<guess>@<initial rho>`` (OSQP's
rho adaptation on, or off with ``:fixed``; every other setting the default) and compares each with the default cold start
(``cold``, rho 0.1): per set the mean QP-iteration cut and the share of instances more than 5 %
worse than cold; per category the cut pooled over both environments (issue 3's bar). ``nn`` runs
on the sampler's four categories only; ``auto`` on the harder ISS sets too.

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python bench/warm_rho_probe.py --per-set 100 \
        --arms nn@0.1 nn@1 auto@0.1 auto@1 -o bench/results/warm_rho_probe_n40.json
    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python bench/warm_rho_probe.py --per-set 4 --num-knots 800 \
        --categories TransOnly Trans+RotOnly Obs_Seen --arms cold@1 nn@0.1 nn@1 \
        -o bench/results/warm_rho_probe_n800.json
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from planner_scp import gusto
from planner_scp.auto_guess import auto_guess
from planner_scp.guesses import resolve_guess
from planner_scp.learning.evaluate import AUTO_WORSE_MARGIN
from planner_scp.learning.sampler import CATEGORIES, HARD_CATEGORIES, HARD_ENVIRONMENT, sample_problem

WORSE = 1.0 + AUTO_WORSE_MARGIN  # issue 6: "worse than cold by more than 5 % QP iterations"


def parse_arm(arm: str) -> tuple[str, float, bool]:
    """``<guess>@<rho>`` (adaptation on) or ``<guess>@<rho>:fixed`` -> (guess, rho, adaptive)."""
    guess, _, rest = arm.partition("@")
    rho, _, mode = rest.partition(":")
    if guess not in ("cold", "nn", "auto") or not rho or mode not in ("", "fixed"):
        raise ValueError(f"arm '{arm}': expected cold@RHO, nn@RHO or auto@RHO, optionally with :fixed")
    return guess, float(rho), mode != "fixed"


def solve_instance(env: str, cat: str, index: int, seed: int, num_knots: int, arms: list[str]) -> dict:
    problem = sample_problem(env, cat, seed, index, num_knots).problem
    row = {"set": f"{env}/{cat}", "index": index}
    res = gusto.plan(problem, gusto.GustoConfig(), "cold")
    row["cold"] = (res.status.name == "SOLVED", res.qp_iterations)
    guesses = {"cold": "cold"}
    for arm in arms:
        kind, rho, adaptive = parse_arm(arm)
        if kind == "nn" and cat not in CATEGORIES:
            continue
        if kind not in guesses:
            guesses[kind] = auto_guess(problem)[0] if kind == "auto" else resolve_guess(kind, problem)[0]
        res = gusto.plan(problem, gusto.GustoConfig(osqp_rho=rho, osqp_adaptive_rho=adaptive), guesses[kind])
        row[arm] = (res.status.name == "SOLVED", res.qp_iterations)
    return row


def summarise(rows: list[dict], arms: list[str]) -> dict:
    sets, pooled = {}, {}
    for name in dict.fromkeys(r["set"] for r in rows):
        base = [r for r in rows if r["set"] == name and r["cold"][0]]
        cells = {}
        for arm in arms:
            mine = [r for r in base if arm in r]
            if not mine:
                continue
            cold = np.array([r["cold"][1] for r in mine], float)
            warm = np.array([r[arm][1] for r in mine], float)
            cells[arm] = {"n": len(mine), "cold_qp_mean": float(cold.mean()), "qp_mean": float(warm.mean()),
                          "cut": float(1 - warm.mean() / cold.mean()),
                          "worse_5pct_share": float(np.mean(warm > WORSE * cold)),
                          "unsolved": sum(not r[arm][0] for r in mine)}
            acc = pooled.setdefault(name.split("/")[1], {}).setdefault(arm, [0.0, 0.0])
            acc[0] += cold.sum()
            acc[1] += warm.sum()
        sets[name] = cells
    cuts = {cat: {arm: float(1 - w / c) for arm, (c, w) in arms_.items()} for cat, arms_ in pooled.items()}
    return {"sets": sets, "pooled_cut": cuts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-set", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--num-knots", type=int, default=40)
    parser.add_argument("--categories", nargs="*", default=list(CATEGORIES), choices=list(CATEGORIES))
    parser.add_argument("--hard", action=argparse.BooleanOptionalAction, default=None,
                        help="the harder ISS sets too (default: when no --categories is given)")
    parser.add_argument("--arms", nargs="+", default=["nn@0.1", "nn@1", "auto@0.1", "auto@1"])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("-o", "--output", default="bench/results/warm_rho_probe_n40.json")
    args = parser.parse_args()
    for arm in args.arms:
        try:
            parse_arm(arm)
        except ValueError as exc:
            parser.error(f"--arms: {exc}")
    hard = args.hard if args.hard is not None else args.categories == list(CATEGORIES)
    sets = [(env, cat) for cat in args.categories for env in ("iss", "granite")]
    if hard:
        sets += [(HARD_ENVIRONMENT, cat) for cat in HARD_CATEGORIES]
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(solve_instance, env, cat, i, args.seed, args.num_knots, args.arms)
                   for env, cat in sets for i in range(args.per_set)]
        rows = [f.result() for f in futures]
    out = {"seed": args.seed, "per_set": args.per_set, "num_knots": args.num_knots, "arms": args.arms,
           "seconds": round(time.time() - t0, 1), **summarise(rows, args.arms), "instances": rows}
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    for name, cells in out["sets"].items():
        print(f"{name:24s}", " | ".join(f"{arm} {c['cut']:+.1%} worse {c['worse_5pct_share']:.0%}"
                                         for arm, c in cells.items()))
    for cat, cuts in out["pooled_cut"].items():
        print(f"pooled {cat:17s}", " | ".join(f"{arm} {cut:+.1%}" for arm, cut in cuts.items()))


if __name__ == "__main__":
    main()
