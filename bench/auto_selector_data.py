"""Validation data for the ``auto`` guess's candidate selector (issue 6): every candidate solved.

For seeded problems of a *validation* seed (2000: training used 1, the test sets 1000) of the sampler's
categories in both environments and its harder ISS sets (``HARD_CATEGORIES``), solves GuSTO
from each candidate of :func:`planner_scp.auto_guess.candidates` and records the candidates'
scores and QP iterations. ``planner_scp.auto_guess`` is calibrated on these rows, never on the
test sets. The obstacle-set model's guess (``nn_set``) is solved too, to judge whether it would earn
a place among ``auto``'s candidates; the summary printed at the end compares the lowest-score pick
with and without it.

    nice -n 10 .venv/bin/python bench/auto_selector_data.py --per-category 25 -o bench/results/auto_selector_data.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from planner_scp.auto_guess import score
from planner_scp.geometric import geometric_guess
from planner_scp.guesses import cold_guess
from planner_scp.gusto import plan
from planner_scp.learning.ood import default_detector
from planner_scp.learning.sampler import CATEGORIES, HARD_CATEGORIES, HARD_ENVIRONMENT, sample_problem
from planner_scp.learning.warm_start import default_set_model_path, learned_candidate


def rows_for(env: str, category: str, index: int, seed: int, num_knots: int) -> dict:
    problem = sample_problem(env, category, seed, index, num_knots).problem
    detector = default_detector()
    row = {"env": env, "category": category, "index": index, "candidates": {},
           "ood": bool(detector is not None and detector.is_ood(problem))}
    # every candidate, the network's too where the OOD detector would drop it
    for kind, traj in (("cold", cold_guess(problem)), ("geometric", geometric_guess(problem)),
                       ("nn", learned_candidate(problem)), ("nn_set", learned_candidate(problem, default_set_model_path()))):
        s = score(problem, traj, kind)
        res = plan(problem, initial_guess=traj)
        row["candidates"][kind] = {"collision": s.collision, "residual": s.residual, "limits": s.limits,
                                   "cost": s.cost, "total": s.total, "qp": res.qp_iterations, "scp": res.scp_iterations,
                                   "solved": res.solved}
    return row


def pick_summary(rows: list[dict]) -> str:
    """Per set: mean QP iterations of the lowest-score candidate among geometric and nn, and with nn_set too."""
    lines = ["| set | n | cold | lowest score of geometric, nn | ... and nn_set | nn_set picked |", "|---|---|---|---|---|---|"]
    for key in sorted({(r["env"], r["category"]) for r in rows}):
        rs = [r for r in rows if (r["env"], r["category"]) == key and r["candidates"]["cold"]["solved"]]
        if not rs or "nn_set" not in rs[0]["candidates"]:
            continue
        cold = np.mean([r["candidates"]["cold"]["qp"] for r in rs])
        cells, picked = [], 0
        for kinds in (("geometric", "nn"), ("geometric", "nn", "nn_set")):
            best = [min(kinds, key=lambda k, r=r: r["candidates"][k]["total"]) for r in rs]
            qp = np.mean([r["candidates"][k]["qp"] for r, k in zip(rs, best, strict=True)])
            cells.append(f"{qp:.0f} ({1 - qp / cold:+.0%})")
            picked = sum(k == "nn_set" for k in best)
        lines.append(f"| {key[0]}/{key[1]} | {len(rs)} | {cold:.0f} | {cells[0]} | {cells[1]} | {picked} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-category", type=int, default=25)
    ap.add_argument("--num-knots", type=int, default=40)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("-o", "--output", default="bench/results/auto_selector_data.json")
    a = ap.parse_args()
    tasks = [(e, c) for e in ("iss", "granite") for c in CATEGORIES] + [(HARD_ENVIRONMENT, c) for c in HARD_CATEGORIES]
    rows, t0 = [], time.time()
    for i in range(a.per_category):
        for env, cat in tasks:
            rows.append(rows_for(env, cat, i, a.seed, a.num_knots))
        print(f"{len(rows)} rows, {time.time() - t0:.0f} s", flush=True)
        Path(a.output).write_text(json.dumps({"config": vars(a), "rows": rows}, indent=1))
    print(pick_summary(rows))


if __name__ == "__main__":
    main()
