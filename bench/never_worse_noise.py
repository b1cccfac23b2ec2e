"""Noise floor of issue 6's "never worse than cold" test, and the test with that noise averaged out.

Issue 6's bar counts the instances where ``auto`` needs more than 5 % more QP (ADMM) iterations than
cold, one solve each. How many ADMM iterations a QP takes is a chaotic function of the solver's path:
this script measures how often the *cold start itself* fails that test against a copy of itself that
differs in nothing that matters:

* ``null_rho``: cold again with OSQP's initial step size rho 1 % larger (0.101 instead of 0.1; the
  same QPs, the same solutions; OSQP's adaptation may replace rho from iteration 50 on anyway);
* ``null_nudge``: cold again from the straight line with its interior positions moved by 0.1 mm
  (normal noise, seeded per instance; granite keeps its plane).

It then repeats issue 6's comparison with that noise averaged out: cold and ``auto`` are each solved
with ``--rho-draws`` initial rhos ``0.1 (1 + 0.01 j)``, j = 0.., and an instance counts as worse when
auto's mean QP iterations over the draws exceed cold's mean by more than 5 % (``expected``). Draw
j = 0 is the default solver, so ``single`` (auto vs cold at j = 0) is the bar's test exactly as
``planner-scp evaluate`` runs it (on the same seed and N it reproduces bench/learning/n40-auto).
``beyond_noise`` counts the instances where even auto's best draw needs more than 5 % more than
cold's worst: worse by more than the solver's own spread.
Rows are the instances where every solve of the instance converged. Not a package change.

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python bench/never_worse_noise.py --per-set 50 \
        -o bench/results/never_worse_noise.json
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from planner_scp.auto_guess import auto_guess
from planner_scp.guesses import cold_guess
from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.evaluate import AUTO_WORSE_MARGIN
from planner_scp.learning.sampler import CATEGORIES, HARD_CATEGORIES, HARD_ENVIRONMENT, sample_problem
from planner_scp.trajectory import Trajectory

SETS = [(env, cat) for env in ("granite", "iss") for cat in CATEGORIES] + \
       [(HARD_ENVIRONMENT, cat) for cat in HARD_CATEGORIES]
WORSE = 1.0 + AUTO_WORSE_MARGIN  # issue 6: "worse than cold by more than 5 % QP iterations"
NUDGE_M = 1e-4


def nudged(problem, cold: Trajectory, index: int) -> Trajectory:
    """The straight line with its interior knots moved by ``NUDGE_M`` (normal, seeded by the instance)."""
    x = cold.x.copy()
    noise = np.random.default_rng(index).normal(scale=NUDGE_M, size=(x.shape[0] - 2, 3))
    if problem.environment.planar:
        noise[:, 2] = 0.0
    x[1:-1, 0:3] += noise
    return Trajectory(t=cold.t, x=x, u=cold.u)


def solve_instance(env: str, cat: str, seed: int, index: int, num_knots: int, draws: int) -> dict:
    problem = sample_problem(env, cat, seed, index, num_knots).problem
    cold = cold_guess(problem)
    auto, kind = auto_guess(problem)
    runs = {"cold": [], "auto": []}
    solved = True
    for j in range(draws):
        cfg = GustoConfig(osqp_rho=0.1 * (1 + 0.01 * j))
        for name, guess in (("cold", cold), ("auto", auto)):
            res = plan(problem, cfg, initial_guess=guess)
            solved &= res.status.name == "SOLVED"
            runs[name].append(res.qp_iterations)
    res = plan(problem, GustoConfig(), initial_guess=nudged(problem, cold, index))
    solved &= res.status.name == "SOLVED"
    return {"set": f"{env}/{cat}", "index": index, "auto_kind": kind, "solved": bool(solved),
            "cold": runs["cold"], "auto": runs["auto"], "cold_nudged": res.qp_iterations}


def _share(worse: np.ndarray) -> dict:
    return {"count": int(worse.sum()), "share": float(worse.mean()) if worse.size else None}


def summarise(rows: list[dict]) -> dict:
    """Per set: the bar's single-solve test, the two null tests, and the draw-averaged test
    (every row has at least two draws: ``main`` refuses fewer)."""
    out = {}
    for env, cat in SETS:
        name = f"{env}/{cat}"
        mine = [r for r in rows if r["set"] == name]
        ok = [r for r in mine if r["solved"]]
        if not ok:
            continue
        cold = np.array([r["cold"] for r in ok], float)
        auto = np.array([r["auto"] for r in ok], float)
        nudge = np.array([r["cold_nudged"] for r in ok], float)
        out[name] = {
            "n": len(ok), "not_all_solved": len(mine) - len(ok),
            "cold_qp_mean": float(cold[:, 0].mean()), "auto_qp_mean": float(auto[:, 0].mean()),
            "auto_cut": float(1 - auto[:, 0].mean() / cold[:, 0].mean()),
            "single": _share(auto[:, 0] > WORSE * cold[:, 0]),
            "null_rho": _share(cold[:, 1] > WORSE * cold[:, 0]),
            "null_nudge": _share(nudge > WORSE * cold[:, 0]),
            "expected": _share(auto.mean(axis=1) > WORSE * cold.mean(axis=1)),
            "beyond_noise": _share(auto.min(axis=1) > WORSE * cold.max(axis=1)),
            "expected_cut": float(1 - auto.mean() / cold.mean()),
            "cold_draw_cv_median": float(np.median(cold.std(axis=1) / cold.mean(axis=1))),
        }
    return out


def _cell(s: dict) -> str:
    return f"{s['share']:.0%} ({s['count']})"


def markdown(summary: dict) -> str:
    lines = [("| set | n | cold QP | auto cut | auto > 5 % worse (bar's test) | cold, rho x 1.01 > 5 % worse "
             "| cold, 0.1 mm nudge > 5 % worse | auto > 5 % worse, means over draws | cut over draws "
             "| auto's best draw > 5 % worse than cold's worst | cold's spread over draws (median CV) |"),
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in summary.items():
        lines.append(f"| {name} | {s['n']} | {s['cold_qp_mean']:.0f} | {s['auto_cut']:+.0%} | {_cell(s['single'])} "
                     f"| {_cell(s['null_rho'])} | {_cell(s['null_nudge'])} | {_cell(s['expected'])} "
                     f"| {s['expected_cut']:+.0%} | {_cell(s['beyond_noise'])} | {s['cold_draw_cv_median']:.1%} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-set", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1000, help="1000: the evaluation's held-out test set")
    parser.add_argument("--num-knots", type=int, default=40)
    parser.add_argument("--rho-draws", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("-o", "--output", default="bench/results/never_worse_noise.json")
    parser.add_argument("--from", dest="saved", help="re-summarise the instances of a saved output instead of solving")
    args = parser.parse_args()
    if args.saved:
        out = json.loads(Path(args.saved).read_text())
        out["sets"] = summarise(out["instances"])
        Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
        print(markdown(out["sets"]))
        return
    if args.rho_draws < 2:
        parser.error("--rho-draws: at least 2 (draw 1 is the null test)")
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(solve_instance, env, cat, args.seed, i, args.num_knots, args.rho_draws)
                   for env, cat in SETS for i in range(args.per_set)]
        rows = [f.result() for f in futures]
    summary = summarise(rows)
    out = {"seed": args.seed, "per_set": args.per_set, "num_knots": args.num_knots, "rho_draws": args.rho_draws,
           "worse_factor": WORSE, "nudge_m": NUDGE_M, "seconds": round(time.time() - t0, 1),
           "sets": summary, "instances": rows}
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    print(markdown(summary))


if __name__ == "__main__":
    main()
