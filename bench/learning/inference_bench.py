"""Warm-start inference time on one CPU thread (issue 3: under 2 ms).

Measures, for the shipped model (or ``--model``), batch-1 calls of

* ``mlp``:   the network alone (features in, 76 coefficients out, incl. normalisation);
* ``guess``: the whole ``nn`` initial guess: features, MLP, replay on the plan's grid, units,
  endpoint fix and clipping -- what ``plan(..., initial_guess="nn")`` adds before its first QP;

at N = 40 and N = 800, over many sampled problems, after a warm-up; wall time and, for the guess,
the thread's CPU time (which excludes preemption by other processes on a loaded machine: the
wall-time tail is scheduling, not work). Writes JSON next to this file.

    PYTHONPATH=. .venv/bin/python bench/learning/inference_bench.py [--model PREFIX] [--repeats 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from planner_scp.learning.offline.sampler import sample_problem
from planner_scp.learning.runtime.features import encode
from planner_scp.learning.runtime.warm_start import default_model_path, load_cached, predict


def _stats(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    return {"median_ms": float(np.median(a)), "mean_ms": float(a.mean()), "p99_ms": float(np.percentile(a, 99)),
            "max_ms": float(a.max()), "calls": int(a.size)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=None, help="model prefix (default: the shipped model)")
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("-o", "--output", default=str(Path(__file__).with_name("inference.json")))
    args = parser.parse_args()
    model = load_cached(args.model)  # sets torch to one thread
    assert torch.get_num_threads() == 1
    results: dict[str, object] = {"model": str(args.model or default_model_path()), "torch": torch.__version__,
                                  "threads": torch.get_num_threads(), "machine": platform.processor() or platform.machine()}
    cats = ("TransOnly", "Trans+RotOnly", "Obs_Seen", "Obs_OOD")
    for n in (40, 800):
        problems = [sample_problem(env, c, 99, i, n).problem for env in ("iss", "granite") for c in cats for i in range(8)]
        feats = [encode(p)[0] for p in problems]
        for p in problems[:10]:
            predict(p, model)
        mlp, guess, guess_cpu = [], [], []
        for k in range(args.repeats):
            p, f = problems[k % len(problems)], feats[k % len(feats)]
            t0 = time.perf_counter()
            model.predict(f)
            t1 = time.perf_counter()
            c1 = time.thread_time()
            predict(p, model)
            c2 = time.thread_time()
            t2 = time.perf_counter()
            mlp.append(t1 - t0)
            guess.append(t2 - t1)
            guess_cpu.append(c2 - c1)
        results[f"N={n}"] = {"mlp": _stats(mlp), "guess": _stats(guess), "guess_thread_cpu": _stats(guess_cpu)}
    results["load_average_1min_at_end"] = os.getloadavg()[0]
    Path(args.output).write_text(json.dumps(results, indent=1) + "\n")
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
