"""Issue 6 benchmark: the ``auto`` initial guess against cold (and the plain network), paired per instance.

Held-out sets (seed 1000, as the learning evaluation; training used seed 1): the four categories of
the sampler in both environments, plus harder ISS sets: an obstacle on the straight line
(``Obs_Line``), two and three obstacles (``Obs_2``, ``Obs_3``), long JEM traverses with an obstacle
on the line (``Long``). Writes bench/results/auto_eval.json and prints a Markdown table.

    nice -n 10 .venv/bin/python bench/eval_auto.py --per-category 30 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np

from planner_scp.gusto import plan
from planner_scp.learning.sampler import sample_problem
from planner_scp.problem import Box, PlanProblem, ProblemError, State, load_environment

BASE = ("TransOnly", "Trans+RotOnly", "Obs_Seen", "Obs_OOD")
HARD = ("Obs_Line", "Obs_2", "Obs_3", "Long")
METHODS = ("cold", "nn", "auto")


def hard_problem(kind: str, index: int, seed: int, num_knots: int) -> PlanProblem:
    env = load_environment("iss")
    rng = np.random.default_rng([seed, HARD.index(kind), index, 77])
    ws = env.sampling["workspace"]
    lo, hi = np.asarray(ws["min"]), np.asarray(ws["max"])
    smin, smax = np.asarray(env.sampling["obstacle_size_min"]), np.asarray(env.sampling["obstacle_size_max"])
    for _ in range(2000):
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if kind == "Long":
            a[1], b[1] = rng.uniform(-9.2, -8.4), rng.uniform(-3.6, -2.8)
        if np.linalg.norm(b - a) < 1.0:
            continue
        n_obs = {"Obs_Line": 1, "Obs_2": 2, "Obs_3": 3, "Long": 1}[kind]
        boxes = []
        for j in range(n_obs):
            s = rng.uniform(0.25, 0.75) if j == 0 else rng.uniform(0.15, 0.85)
            c = a + s * (b - a) + (rng.normal(scale=0.05, size=3) if j == 0 else rng.normal(scale=0.35, size=3))
            size = rng.uniform(smin, smax)
            boxes.append(Box(c - size / 2, c + size / 2))
        q0 = _quat(rng)
        q1 = _quat(rng)
        try:
            return PlanProblem.create(env, State(a, q0), State(b, q1), boxes, num_knots=num_knots,
                                      name=f"iss-{kind}-{seed}-{index}")
        except ProblemError:
            continue
    raise RuntimeError(kind)


def _quat(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def _solve(task):
    env, cat, idx, seed, n = task
    pb = hard_problem(cat, idx, seed, n) if cat in HARD else sample_problem(env, cat, seed, idx, n).problem
    row = {"env": env, "category": cat, "index": idx}
    for m in METHODS:
        t = time.perf_counter()
        r = plan(pb, initial_guess=m)
        row[m] = {"solved": r.solved, "qp": r.qp_iterations, "scp": r.scp_iterations, "cost": r.cost,
                  "time": time.perf_counter() - t, "guess": r.initial_guess}
    return row


def summarise(rows):
    out = {}
    for key in sorted({(r["env"], r["category"]) for r in rows}):
        rs = [r for r in rows if (r["env"], r["category"]) == key and r["cold"]["solved"]]
        if not rs:
            continue
        cold = np.array([r["cold"]["qp"] for r in rs], float)
        s = {"n": len(rs)}
        for m in ("nn", "auto"):
            w = np.array([r[m]["qp"] for r in rs], float)
            ok = np.array([r[m]["solved"] for r in rs])
            s[m] = {"solved": float(ok.mean()), "mean_qp": float(w.mean()), "cold_mean_qp": float(cold.mean()),
                    "reduction": float(1 - w.mean() / cold.mean()),
                    "share_worse_5pct": float(np.mean(w > 1.05 * cold)),
                    "cost_rel": float(np.mean([r[m]["cost"] / r["cold"]["cost"] - 1 for r in rs if r[m]["solved"]]
                                              or [np.nan])),
                    "picks": {k: int(sum(r[m]["guess"] == k for r in rs)) for k in {r[m]["guess"] for r in rs}}}
        out[f"{key[0]}|{key[1]}"] = s
    return out


def markdown(summary) -> str:
    lines = ["| env | category | n | cold QP | nn QP (red.) | auto QP (red.) | auto worse >5 % | auto cost vs cold | auto picks |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key, s in summary.items():
        env, cat = key.split("|")
        nn, au = s["nn"], s["auto"]
        picks = ", ".join(f"{k}:{v}" for k, v in sorted(au["picks"].items()))
        lines.append(f"| {env} | {cat} | {s['n']} | {au['cold_mean_qp']:.0f} | {nn['mean_qp']:.0f} ({nn['reduction']:+.0%}) | "
                     f"{au['mean_qp']:.0f} ({au['reduction']:+.0%}) | {au['share_worse_5pct']:.0%} | "
                     f"{au['cost_rel']:+.2%} | {picks} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-category", type=int, default=30)
    ap.add_argument("--num-knots", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="bench/results/auto_eval.json")
    a = ap.parse_args()
    tasks = [(e, c, i, a.seed, a.num_knots) for e in ("iss", "granite") for c in BASE for i in range(a.per_category)]
    tasks += [("iss", c, i, a.seed, a.num_knots) for c in HARD for i in range(a.per_category)]
    rows = []
    t0 = time.time()
    with mp.get_context("spawn").Pool(a.jobs) as pool:
        for row in pool.imap_unordered(_solve, tasks, chunksize=2):
            rows.append(row)
            if len(rows) % 20 == 0:
                Path(a.out).write_text(json.dumps({"partial": True, "rows": rows, "summary": summarise(rows)}, indent=1))
                print(f"{len(rows)}/{len(tasks)} {time.time() - t0:.0f} s", flush=True)
    summary = summarise(rows)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"partial": False, "config": vars(a), "summary": summary, "rows": rows}, indent=1))
    print(markdown(summary))


if __name__ == "__main__":
    main()
