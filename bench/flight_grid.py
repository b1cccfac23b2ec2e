"""Flight-grid solver benchmark (issue 21): GuSTO at the ISS session's 20 Hz grid, cold and warm, beside
CasADi + IPOPT on the same problems and grid in the same run.

Problems: the ten files of ``bench/problems/flight_grid/`` (ISS and granite; translation, rotation up to
180 deg, one or two boxes; ``time_step_s: 0.05``, N = 310-1260), look-alikes of issue 21's unseen set.
Per problem, one after the other in one process (the first plan of the process is a warm-up, not timed):

* GuSTO with the default ``GustoConfig`` from ``cold`` (the flight's start), ``auto`` and ``nn``, and
  ``cold_clarabel``: cold with the interior-point fallback (``osqp_fallback: clarabel`` after
  ``osqp_max_iter: 250`` ADMM iterations, ``planner_scp.scp.qp.interior_point``); *solved*
  means status ``solved`` AND the independent ``planner_scp.core.feasibility.check`` of the trajectory
  passes; plan time is the result's ``solve_time_s`` (what the choreographer's 10 s deadline bounds),
  the median of ``--repeats`` plans (3; the rows interleaved), since single plans of 0.1 s read up to
  twice that on this machine;
* IPOPT (``bench/ipopt_peer.py``, same discretisation, cold guess): status, cost, the solver call's wall time,
  the median of as many runs, each after the GuSTO rows of the same repeat (a single IPOPT run beside
  the median of three plans let one slow or fast spell of the machine into the ratio).

Headline figures (the bar of issue 21): every GuSTO plan solved and feasible, the longest plan time per
start, and the median over problems IPOPT solves of (cold plan time / IPOPT time). Results:
``bench/results/flight_grid.json`` (rewritten after every problem). Run niced, on an otherwise idle machine
for the times::

    nice -n 5 env PYTHONPATH=. .venv/bin/python bench/flight_grid.py
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO))
sys.path.insert(1, str(HERE))

from planner_scp.core.feasibility import check
from planner_scp.files.problem_file import load_problem
from planner_scp.learning.runtime.warm_start import provider
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan

PROBLEMS = HERE / "problems" / "flight_grid"
OUT = HERE / "results" / "flight_grid.json"
#: row -> (initial guess, solver settings over the defaults)
ROWS = {"cold": ("cold", {}), "auto": ("auto", {}), "nn": ("nn", {}),
        "cold_clarabel": ("cold", {"osqp_fallback": "clarabel", "osqp_max_iter": 250})}
STARTS = tuple(ROWS)
DEADLINE_S = 10.0
IPOPT_RATIO_BAR = 0.15


def gusto_row(problem, start: str, config: GustoConfig) -> dict:
    res = plan(problem, config, provider(start) if start in ("auto", "nn") else start)
    feasible = bool(res.trajectory is not None and check(problem, res.trajectory).feasible)
    return {"status": res.status.value, "feasible": feasible, "solved": bool(res.solved and feasible),
            "plan_time_s": res.solve_time_s, "osqp_time_s": res.qp_time_s, "scp_iterations": res.scp_iterations,
            "qp_iterations": res.qp_iterations, "newton_steps": res.newton_steps,
            "cost": float(res.cost), "initial_guess": res.initial_guess,
            "qp_iterations_per_scp": [h.qp_iterations for h in res.history],
            "fallback_solves": sum(h.qp_solver != "osqp" for h in res.history)}


def median_run(runs: list[dict], time_key: str = "plan_time_s") -> dict:
    """One row from repeated runs of the same problem and solver: the first run's record with the median
    time (and every run's time: ``plan_times_s``, ``wall_times_s``);
    ``repeatable`` says whether all runs took the same iterations."""
    out = dict(runs[0])
    times = [r[time_key] for r in runs]
    out[time_key] = float(np.median(times))
    out[time_key.replace("_time_s", "_times_s")] = times
    key = "qp_iterations_per_scp" if "qp_iterations_per_scp" in runs[0] else "iterations"
    out["repeatable"] = all(r[key] == runs[0][key] for r in runs)
    return out


def ipopt_row(problem) -> dict:
    import ipopt_peer

    res = ipopt_peer.solve(problem)
    return {"status": res.status, "success": bool(res.success), "feasible": bool(res.feasible),
            "solved": bool(res.success and res.feasible), "wall_time_s": res.wall_time_s, "cost": res.cost,
            "iterations": res.iterations}


def summary(rows: list[dict]) -> dict:
    out: dict = {"problems": len(rows)}
    for start in STARTS:
        runs = [r[start] for r in rows if start in r]
        times = [g["plan_time_s"] for g in runs]
        out[start] = {"solved": sum(g["solved"] for g in runs), "runs": len(runs),
                      "max_plan_time_s": max(times, default=float("nan")),
                      "median_plan_time_s": float(np.median(times)) if times else float("nan"),
                      "over_deadline": sum(t > DEADLINE_S for t in times),
                      "mean_qp_iterations": float(np.mean([g["qp_iterations"] for g in runs])) if runs else float("nan"),
                      "mean_scp_iterations": float(np.mean([g["scp_iterations"] for g in runs])) if runs else float("nan")}
    for name in ("cold", "cold_clarabel"):
        ratios = [r[name]["plan_time_s"] / r["ipopt"]["wall_time_s"] for r in rows
                  if r.get("ipopt", {}).get("solved") and r.get(name, {}).get("solved")]
        out[f"{name}_over_ipopt"] = {"pairs": len(ratios), "bar": IPOPT_RATIO_BAR,
                                     "median": float(np.median(ratios)) if ratios else float("nan")}
    paired = out["cold_over_ipopt"]["pairs"]
    out["bar_pass"] = bool(all(out[s]["solved"] == out[s]["runs"] and out[s]["over_deadline"] == 0
                               for s in ("cold", "auto"))
                           and paired and out["cold_over_ipopt"]["median"] <= IPOPT_RATIO_BAR)
    return out


def markdown(doc: dict) -> str:
    s = doc["summary"]
    lines = ["| problem | N | " + " | ".join(f"{k}: SCP / QP it, plan s" for k in STARTS) + " | IPOPT: status, s |",
             "|---|---|" + "---|" * len(STARTS) + "---|"]
    for r in doc["rows"]:
        cells = [f"{r[k]['scp_iterations']} / {r[k]['qp_iterations']}, {r[k]['plan_time_s']:.2f}"
                 + ("" if r[k]["solved"] else " (NOT solved)") for k in STARTS]
        ip = r.get("ipopt", {})
        ipt = f"{ip.get('status', '-')}, {ip.get('wall_time_s', float('nan')):.1f}" if ip else "-"
        lines.append(f"| {r['problem']} | {r['num_knots']} | " + " | ".join(cells) + f" | {ipt} |")
    lines += ["", "; ".join(f"{k}: {s[k]['solved']}/{s[k]['runs']} solved and feasible, longest plan "
                            f"{s[k]['max_plan_time_s']:.2f} s, median {s[k]['median_plan_time_s']:.2f} s"
                            for k in STARTS),
              *(f"median {k} plan time / IPOPT time over the {s[k + '_over_ipopt']['pairs']} problems IPOPT "
                f"solves: {s[k + '_over_ipopt']['median']:.3f} (bar <= {IPOPT_RATIO_BAR})"
                for k in ("cold", "cold_clarabel"))]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-ipopt", action="store_true", help="GuSTO only")
    parser.add_argument("--only", default=None, help="comma-separated problem names")
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs per row, IPOPT's too; a row's time is their median")
    parser.add_argument("-o", "--out", default=str(OUT))
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats: must be at least 1, got {args.repeats}")
    files = sorted(PROBLEMS.glob("*.yaml"))
    if args.only:
        files = [f for f in files if f.stem in args.only.split(",")]
    config = GustoConfig()
    configs = {name: config.with_overrides(overrides) for name, (_, overrides) in ROWS.items()}
    plan(load_problem(files[0]), config, provider("auto"))  # warm-up: imports, torch, the model, the OOD detector
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=REPO,
                            check=False).stdout.strip()
    doc = {"meta": {"commit": commit, "machine": platform.platform(), "cpus": os.cpu_count(), "repeats": args.repeats,
                    "load_average_start": os.getloadavg(), "started": time.strftime("%Y-%m-%d %H:%M:%S")},
           "rows": []}
    for f in files:
        problem = load_problem(f)
        row = {"problem": f.stem, "num_knots": problem.num_knots, "horizon_s": problem.horizon_s}
        runs: dict[str, list[dict]] = {name: [] for name in ROWS}
        ipopt_runs: list[dict] = []
        for _ in range(args.repeats):  # the rows interleaved, so that a slow spell of the machine hits them alike
            for name, (start, _) in ROWS.items():
                runs[name].append(gusto_row(problem, start, configs[name]))
            if not args.no_ipopt:
                ipopt_runs.append(ipopt_row(problem))
        for name in ROWS:
            row[name] = median_run(runs[name])
        if ipopt_runs:
            row["ipopt"] = median_run(ipopt_runs, "wall_time_s")
        doc["rows"].append(row)
        doc["summary"] = summary(doc["rows"])
        doc["meta"]["load_average_end"] = os.getloadavg()
        Path(args.out).write_text(json.dumps(doc, indent=1))
        print(f"{f.stem} N={problem.num_knots}: " + ", ".join(
            f"{k} {row[k]['plan_time_s']:.2f} s {row[k]['scp_iterations']}/{row[k]['qp_iterations']}"
            + ("" if row[k]["solved"] else " NOT SOLVED") for k in STARTS)
            + (f", ipopt {row['ipopt']['status']} {row['ipopt']['wall_time_s']:.1f} s" if "ipopt" in row else ""),
            flush=True)
    print(markdown(doc))
    return 0 if doc["summary"]["bar_pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
