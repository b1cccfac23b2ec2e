"""Probe (issue 6): do OSQP's own settings remove ``auto``'s misses against cold? Not a package change.

``auto`` is more than 5 % worse than cold on 6-12 % of the instances of six test sets, and the
loss is in the first QP of the plan (bench/README.md, issue 6). The first QP also moves OSQP's step
size rho from its initial 0.1 to 0.3-8 by two to four adaptive updates. This probe solves a
*validation* seed (2000; training used 1, the test sets 1000) cold and with ``auto`` under variants
of the settings GustoConfig does not expose (adaptive-rho tolerance, initial rho), plus one
diagnostic that no solver could use: ``own_rho`` restarts each plan with the initial rho set to
the value its first QP ended at in a default run, so that the first QP needs no rho adaptation;
the ``fixed`` variants switch adaptation off (rho held at its initial value).
Per set it writes the mean QP iterations, auto's cut and the share of instances where auto needs
more than 5 % more QP iterations than cold (issue 6's "never worse" test). Each variant patches
the unpatched solver methods in the worker process that runs it; the package is not changed.

    nice -n 10 .venv/bin/python bench/osqp_settings_probe.py --per-set 30 -o bench/results/osqp_settings_probe.json
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import osqp

import planner_scp.qp as qpm
from planner_scp import gusto
from planner_scp.auto_guess import auto_guess
from planner_scp.learning.evaluate import AUTO_WORSE_MARGIN
from planner_scp.learning.sampler import CATEGORIES, HARD_CATEGORIES, HARD_ENVIRONMENT, sample_problem

VARIANTS: dict[str, dict] = {
    "default": {},
    "adaptive_rho_tolerance=2": {"adaptive_rho_tolerance": 2.0},
    "adaptive_rho_tolerance=3": {"adaptive_rho_tolerance": 3.0},
    "rho=0.5": {"rho": 0.5},
    "rho=1": {"rho": 1.0},
    "rho=0.5, adaptive_rho_tolerance=2": {"rho": 0.5, "adaptive_rho_tolerance": 2.0},
    "own_rho": {},
    "rho=0.5 fixed": {"rho": 0.5, "adaptive_rho": False},
    "rho=1 fixed": {"rho": 1.0, "adaptive_rho": False},
    "rho=2 fixed": {"rho": 2.0, "adaptive_rho": False},
    "adaptive_rho_interval=25": {"adaptive_rho_interval": 25},
    "adaptive_rho_interval=100": {"adaptive_rho_interval": 100},
    "adaptive_rho_interval=200": {"adaptive_rho_interval": 200},
}
WORSE = 1.0 + AUTO_WORSE_MARGIN  # issue 6: "worse than cold by more than 5 % QP iterations"
# TransOnly is left out: auto takes the cold guess there, so every variant is level by construction
SETS = [(env, cat) for env in ("granite", "iss") for cat in CATEGORIES if cat != "TransOnly"] + \
       [(HARD_ENVIRONMENT, cat) for cat in HARD_CATEGORIES]


# the unpatched methods: a worker process that runs several variants patches these, never its own patches
_BASE_SETTINGS = gusto.GustoConfig.osqp_settings
_BASE_INIT = qpm.ConvexSubproblem.__init__
_BASE_SOLVE = osqp.OSQP.solve


def _patch(extra: dict, first_rho: list[float], forced_rho: list[float | None]) -> None:
    """Route ``extra`` into every OSQP setup; record each QP's final rho; force the initial rho."""
    gusto.GustoConfig.osqp_settings = lambda self: {**_BASE_SETTINGS(self), **extra}

    def init(self, problem, lin, trust_region, penalty, settings, scale_variables=True):
        if forced_rho[0] is not None:
            settings = {**settings, "rho": forced_rho[0]}
        _BASE_INIT(self, problem, lin, trust_region, penalty, settings, scale_variables)

    def solve(self, *args, **kwargs):
        res = _BASE_SOLVE(self, *args, **kwargs)
        first_rho.append(float(res.info.rho_estimate))
        return res

    qpm.ConvexSubproblem.__init__ = init
    osqp.OSQP.solve = solve


def run_variant(name: str, per_set: int, seed: int, num_knots: int) -> dict:
    first_rho: list[float] = []
    forced: list[float | None] = [None]
    _patch(VARIANTS[name], first_rho, forced)
    cfg = gusto.GustoConfig()
    t0 = time.time()
    summary = {}
    for env, cat in SETS:
        pairs = []
        for index in range(per_set):
            problem = sample_problem(env, cat, seed, index, num_knots).problem
            guess, _ = auto_guess(problem)
            result = []
            for initial in ("cold", guess):
                forced[0] = None
                first_rho.clear()
                res = gusto.plan(problem, cfg, initial_guess=initial)
                if name == "own_rho" and first_rho:
                    forced[0] = first_rho[0]
                    res = gusto.plan(problem, cfg, initial_guess=initial)
                result.append(res)
            if all(r.status.name == "SOLVED" for r in result):
                pairs.append((result[0].qp_iterations, result[1].qp_iterations))
        cold, auto = (np.array(col, float) for col in zip(*pairs)) if pairs else (np.zeros(0), np.zeros(0))
        summary[f"{env}/{cat}"] = {
            "n": len(pairs), "not_both_solved": per_set - len(pairs),
            "cold_qp_mean": float(cold.mean()) if pairs else None, "auto_qp_mean": float(auto.mean()) if pairs else None,
            "auto_cut": float(1 - auto.mean() / cold.mean()) if pairs else None,
            "auto_worse_5pct_share": float(np.mean(auto > WORSE * cold)) if pairs else None,
            "auto_worse_5pct_count": int(np.sum(auto > WORSE * cold)),
        }
    return {"settings": VARIANTS[name], "seconds": round(time.time() - t0, 1), "sets": summary}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-set", type=int, default=30)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--num-knots", type=int, default=40)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS))
    parser.add_argument("-o", "--output", default="bench/results/osqp_settings_probe.json")
    args = parser.parse_args()
    unknown = sorted(set(args.variants) - set(VARIANTS))
    if unknown:
        parser.error(f"--variants: unknown {unknown} (known: {list(VARIANTS)})")
    out = {"seed": args.seed, "per_set": args.per_set, "num_knots": args.num_knots, "variants": {}}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {name: pool.submit(run_variant, name, args.per_set, args.seed, args.num_knots)
                   for name in args.variants}
        for name, future in futures.items():
            out["variants"][name] = future.result()
            sets = out["variants"][name]["sets"]
            misses = sum(s["auto_worse_5pct_count"] for s in sets.values())
            failing = [k for k, s in sets.items() if (s["auto_worse_5pct_share"] or 0) > 0.05]
            print(f"{name:36s} misses {misses:3d}  sets over 5 %: {', '.join(failing) or 'none'}", flush=True)
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    print("| variant | " + " | ".join(k for k in out["variants"]["default" if "default" in out["variants"]
                                                     else args.variants[0]]["sets"]) + " |")
    for name, v in out["variants"].items():
        cells = [f"{s['auto_cut']:+.0%} / {s['auto_worse_5pct_share']:.0%}" if s["n"] else "-" for s in v["sets"].values()]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
