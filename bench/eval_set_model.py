"""Issue 6: the obstacle-set model (``nn_set``) against the paper's MLP (``nn``) and cold, paired per instance.

Held-out sets at N = 40 (seed 1000; training used seeds 1-3, and the multi-obstacle training category
``Obs_Multi`` draws from its own random stream; seed 2000 served to choose between candidate models):
the sampler's ``Trans+RotOnly`` (no obstacle: the set model sees an empty set), ``Obs_Seen`` and
``Obs_OOD`` in both environments, and the sampler's harder ISS sets (``Obs_Line``: one box on the straight
line; ``Obs_2``/``Obs_3``: two and three boxes). Every instance is solved three times from the same
problem -- cold, MLP warm start, set-model warm start -- through ``gusto.plan`` with the default
``GustoConfig``. One process, sequential (one core); writes bench/results/set_model_eval.json
(rows, per-set summary with bootstrap CIs, git commit, model hashes) and prints a Markdown table.

    OMP_NUM_THREADS=1 nice -n 5 .venv/bin/python bench/eval_set_model.py --per-set 30
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import time
from pathlib import Path

import numpy as np

from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.sampler import sample_problem
from planner_scp.learning.warm_start import (
    default_model_path,
    default_set_model_path,
    load_cached,
    predict,
)

SETS = (("iss", "Trans+RotOnly"), ("granite", "Trans+RotOnly"), ("iss", "Obs_Seen"), ("granite", "Obs_Seen"),
        ("iss", "Obs_OOD"), ("granite", "Obs_OOD"), ("iss", "Obs_Line"), ("iss", "Obs_2"), ("iss", "Obs_3"))
METHODS = ("cold", "nn", "nn_set")


def problem_of(env: str, category: str, index: int, seed: int, num_knots: int):
    """The ``index``-th held-out problem of a set (the sampler's categories, the harder ones included)."""
    return sample_problem(env, category, seed, index, num_knots).problem


def solve_instance(env: str, category: str, index: int, seed: int, num_knots: int, models: dict) -> dict:
    """One row: every method on the same problem."""
    pb = problem_of(env, category, index, seed, num_knots)
    row = {"env": env, "category": category, "index": index, "obstacles": len(pb.obstacles)}
    config = GustoConfig()
    for m in METHODS:
        guess_time = 0.0
        guess = "cold"
        if m != "cold":
            t = time.perf_counter()
            guess = predict(pb, models[m])
            guess_time = time.perf_counter() - t
        t = time.perf_counter()
        r = plan(pb, config, initial_guess=guess)
        row[m] = {"solved": bool(r.solved), "status": r.status.value, "qp": int(r.qp_iterations),
                  "scp": int(r.scp_iterations), "cost": float(r.cost) if r.cost is not None else None,
                  "time_s": time.perf_counter() - t, "guess_time_s": guess_time}
    return row


def _ci(values: np.ndarray, stat, rng: np.random.Generator, reps: int = 2000) -> list[float]:
    """95 % percentile bootstrap interval of ``stat`` over paired rows ``values``."""
    idx = rng.integers(0, len(values), size=(reps, len(values)))
    boots = np.array([stat(values[i]) for i in idx])
    return [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))]


def summarise(rows: list[dict]) -> dict:
    """Per set and method: paired over the instances cold solved (failed warm solves keep their QP count)."""
    rng = np.random.default_rng(0)
    out = {}
    for env, cat in SETS:
        rs = [r for r in rows if (r["env"], r["category"]) == (env, cat) and r["cold"]["solved"]]
        if not rs:
            continue
        cold = np.array([r["cold"]["qp"] for r in rs], float)
        s: dict = {"n": len(rs), "n_total": sum((r["env"], r["category"]) == (env, cat) for r in rows),
                   "cold_mean_qp": float(cold.mean())}
        for m in ("nn", "nn_set"):
            w = np.array([r[m]["qp"] for r in rs], float)
            pair = np.stack([cold, w], axis=1)
            both = [r for r in rs if r[m]["solved"]]
            s[m] = {"solved": float(np.mean([r[m]["solved"] for r in rs])), "mean_qp": float(w.mean()),
                    "reduction": float(1 - w.mean() / cold.mean()),
                    "reduction_ci95": _ci(pair, lambda p: 1 - p[:, 1].mean() / p[:, 0].mean(), rng),
                    "share_worse_5pct": float(np.mean(w > 1.05 * cold)),
                    "cost_rel": float(np.mean([r[m]["cost"] / r["cold"]["cost"] - 1 for r in both]) if both else np.nan),
                    "mean_scp": float(np.mean([r[m]["scp"] for r in rs])),
                    "guess_time_ms": float(1e3 * np.mean([r[m]["guess_time_s"] for r in rs]))}
        mlp = np.array([r["nn"]["qp"] for r in rs], float)
        st = np.array([r["nn_set"]["qp"] for r in rs], float)
        pair = np.stack([mlp, st], axis=1)
        s["set_vs_mlp"] = {"qp_reduction": float(1 - st.mean() / mlp.mean()),
                           "qp_reduction_ci95": _ci(pair, lambda p: 1 - p[:, 1].mean() / p[:, 0].mean(), rng),
                           "share_set_better_5pct": float(np.mean(st < 0.95 * mlp)),
                           "share_set_worse_5pct": float(np.mean(st > 1.05 * mlp))}
        out[f"{env}|{cat}"] = s
    return out


def markdown(summary: dict) -> str:
    lines = [("| env | set | n | cold QP | MLP QP (red. [95 % CI]) | set QP (red. [95 % CI]) | worse >5 % MLP / set | "
              "solved MLP / set | cost vs cold MLP / set | set vs MLP QP [95 % CI] |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    for key, s in summary.items():
        env, cat = key.split("|")
        a, b, v = s["nn"], s["nn_set"], s["set_vs_mlp"]
        ci = lambda c: f"[{c[0]:+.0%}, {c[1]:+.0%}]"
        lines.append(f"| {env} | {cat} | {s['n']} | {s['cold_mean_qp']:.0f} | {a['mean_qp']:.0f} ({a['reduction']:+.0%} "
                     f"{ci(a['reduction_ci95'])}) | {b['mean_qp']:.0f} ({b['reduction']:+.0%} {ci(b['reduction_ci95'])}) | "
                     f"{a['share_worse_5pct']:.0%} / {b['share_worse_5pct']:.0%} | {a['solved']:.0%} / {b['solved']:.0%} | "
                     f"{a['cost_rel']:+.2%} / {b['cost_rel']:+.2%} | {v['qp_reduction']:+.0%} {ci(v['qp_reduction_ci95'])} |")
    return "\n".join(lines) + "\n"


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-set", type=int, default=30, help="problems per set and environment (default 30)")
    ap.add_argument("--num-knots", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1000, help="held-out seed (training used 1)")
    ap.add_argument("--mlp", default=None, help="MLP prefix (default: the shipped planner_scp/models/default)")
    ap.add_argument("--set-model", default=None, help="set model prefix (default: planner_scp/models/obstacle_set)")
    ap.add_argument("--out", default="bench/results/set_model_eval.json")
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    paths = {"nn": Path(a.mlp) if a.mlp else default_model_path(),
             "nn_set": Path(a.set_model) if a.set_model else default_set_model_path()}
    models = {m: load_cached(p) for m, p in paths.items()}
    meta = {"git_head": _git("rev-parse", "HEAD"),
            "solver_files_modified": _git("status", "--porcelain", "planner_scp/qp.py", "planner_scp/gusto.py"),
            "config": vars(a), "gusto_config": GustoConfig().to_dict(),
            "models": {m: {"prefix": str(p), "class": models[m].metadata.get("architecture", {}).get("class"),
                           "weights_sha256": _sha(Path(str(p) + ".pt"))} for m, p in paths.items()},
            "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    t0 = time.time()
    tasks = [(env, cat, i) for env, cat in SETS for i in range(a.per_set)]
    for k, (env, cat, i) in enumerate(tasks):
        rows.append(solve_instance(env, cat, i, a.seed, a.num_knots, models))
        if (k + 1) % 10 == 0:
            out.write_text(json.dumps({"partial": True, **meta, "summary": summarise(rows), "rows": rows}, indent=1))
            print(f"{k + 1}/{len(tasks)} {time.time() - t0:.0f} s", flush=True)
    summary = summarise(rows)
    meta["elapsed_s"] = time.time() - t0
    out.write_text(json.dumps({"partial": False, **meta, "summary": summary, "rows": rows}, indent=1))
    print(markdown(summary))


if __name__ == "__main__":
    main()
