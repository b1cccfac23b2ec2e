"""Validation data for the ``auto`` guess's candidate selector (issue 6): every candidate solved.

For seeded problems of a *validation* seed (2000: training used 1, the test sets 1000) of the sampler's
categories in both environments and its harder ISS sets (``HARD_CATEGORIES``), solves GuSTO
from each candidate of :func:`planner_scp.auto_guess.candidates` and records the candidates'
scores and QP iterations. ``planner_scp.auto_guess`` is calibrated on these rows, never on the
test sets. The obstacle-set model's guess (``nn_set``) is solved too, to judge whether it would earn
a place among ``auto``'s candidates; the summary printed at the end compares ``auto``'s pick (the
lowest score) with and without the ``pushed`` path and ``nn_set``.

    nice -n 10 .venv/bin/python bench/auto_selector_data.py --per-category 25 -o bench/results/auto_selector_data.json
    .venv/bin/python bench/auto_selector_data.py --summary -o bench/results/auto_selector_data.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from planner_scp.auto_guess import cold_suffices, score
from planner_scp.geometric import geometric_guess, pushed_guess
from planner_scp.guesses import cold_guess
from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.ood import default_detector
from planner_scp.learning.sampler import CATEGORIES, HARD_CATEGORIES, HARD_ENVIRONMENT, sample_problem
from planner_scp.learning.warm_start import default_set_model_path, learned_candidate


def rows_for(env: str, category: str, index: int, seed: int, num_knots: int, config: GustoConfig | None = None) -> dict:
    problem = sample_problem(env, category, seed, index, num_knots).problem
    detector = default_detector()
    row = {"env": env, "category": category, "index": index, "candidates": {},
           "ood": bool(detector is not None and detector.is_ood(problem)), "cold_suffices": cold_suffices(problem)}
    # every candidate, the network's too where the OOD detector would drop it
    for kind, traj in (("cold", cold_guess(problem)), ("geometric", geometric_guess(problem)), ("pushed", pushed_guess(problem)),
                       ("nn", learned_candidate(problem)), ("nn_set", learned_candidate(problem, default_set_model_path()))):
        if traj is None:
            continue  # no pushed path: the straight line is clear, or pushing it does not clear the boxes
        s = score(problem, traj, kind)
        res = plan(problem, config, initial_guess=traj)
        row["candidates"][kind] = {"collision": s.collision, "residual": s.residual, "limits": s.limits,
                                   "cost": s.cost, "total": s.total, "qp": res.qp_iterations, "scp": res.scp_iterations,
                                   "solved": res.solved}
    return row


def auto_pick(row: dict, kinds: tuple[str, ...]) -> str:
    """The candidate ``auto`` would start from if its candidates were ``kinds`` (cold always among them)."""
    if row.get("cold_suffices"):
        return "cold"
    have = [k for k in ("cold", *kinds) if k in row["candidates"] and not (k == "nn" and row["ood"])]
    return min(have, key=lambda k: row["candidates"][k]["total"])


def pick_summary(rows: list[dict]) -> str:
    """Per set, for ``auto`` with each candidate list: mean QP cut vs cold and the instances more than
    5 % worse than cold (issue 6's test), over the instances cold solved."""
    variants = (("geometric", "nn"), ("geometric", "pushed", "nn"), ("geometric", "pushed", "nn", "nn_set"))
    lines = ["| set | n | cold QP | " + " | ".join("auto of cold, " + ", ".join(v) for v in variants) + " |",
             "|---|---|---|" + "---|" * len(variants)]
    for key in sorted({(r["env"], r["category"]) for r in rows}):
        rs = [r for r in rows if (r["env"], r["category"]) == key and r["candidates"]["cold"]["solved"]]
        if not rs:
            continue
        cold = np.array([r["candidates"]["cold"]["qp"] for r in rs], float)
        cells = []
        for kinds in variants:
            picked = [r["candidates"][auto_pick(r, kinds)] for r in rs]
            qp = np.array([p["qp"] for p in picked], float)
            worse = sum(1 for p, c in zip(picked, cold, strict=True) if not p["solved"] or p["qp"] > 1.05 * c)
            cells.append(f"{1 - qp.mean() / cold.mean():+.0%}, {worse} worse")
        lines.append(f"| {key[0]}/{key[1]} | {len(rs)} | {cold.mean():.0f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-category", type=int, default=25)
    ap.add_argument("--num-knots", type=int, default=40)
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--equality-start", action="store_true", help="solve with GustoConfig.equality_start on")
    ap.add_argument("--summary", action="store_true", help="solve nothing; print the summary of --output")
    ap.add_argument("-o", "--output", default="bench/results/auto_selector_data.json")
    a = ap.parse_args()
    if a.summary:
        print(pick_summary(json.loads(Path(a.output).read_text())["rows"]))
        return
    config = GustoConfig(equality_start=a.equality_start)
    tasks = [(e, c) for e in ("iss", "granite") for c in CATEGORIES] + [(HARD_ENVIRONMENT, c) for c in HARD_CATEGORIES]
    rows, t0 = [], time.time()
    for i in range(a.per_category):
        for env, cat in tasks:
            rows.append(rows_for(env, cat, i, a.seed, a.num_knots, config))
        print(f"{len(rows)} rows, {time.time() - t0:.0f} s", flush=True)
        Path(a.output).write_text(json.dumps({"config": vars(a), "rows": rows}, indent=1))
    print(pick_summary(rows))


if __name__ == "__main__":
    main()
