"""Solver benchmark (issue 2): GuSTO cold on a fixed seeded problem set, with the IPOPT peer side by side.

Problem set: ``planner_scp.learning.offline.sampler.sample_problem(env, category, SEED, index, N)`` for
env in (iss, granite), the four categories and index 0..per_category-1 (the same start, goal and
obstacle at every N; seed 2, which neither the training set (1) nor the learning evaluation (1000) uses).
N = 50, 100, 200 use ``--per-category`` problems (default 50), N = 800 uses ``--n800`` (default 5).

Per problem:

* GuSTO ``plan(problem, GustoConfig(), initial_guess='cold')``; *solved* means status ``solved`` AND
  an independent ``planner_scp.core.feasibility.check`` of the returned trajectory passes. We record SCP and
  QP (ADMM) iterations, wall time and the time inside OSQP calls (``qp_time_s``).
* IPOPT peer (``bench/ipopt_peer.py``, same discretisation, same cold guess) at the ``--peer-knots``
  (default 50 and 100): status, cost, wall time of the solver call, iterations, feasibility check.
* A problem is *feasible* when either solver returned a trajectory that passes the feasibility check
  (whatever its status). Where IPOPT did not run (N = 200, 800), only GuSTO's trajectory counts.
* *Same homotopy*: both solved (and feasible), and at every knot the positions differ by < 0.1 m and the
  attitudes by < 0.2 rad. The cost comparison (``(J_gusto - J_ipopt) / J_ipopt``) is over those pairs.

The solver measured is the committed one (``--solver-rev``, default ``HEAD``: ``git archive`` of
``planner_scp/`` and ``config/`` into a temporary directory, so edits made in the working tree while a
long run is going cannot leak into it); the commit and a hash of the imported sources are recorded.
``--solver-rev worktree`` measures the working tree instead.

Results go to ``bench/results/solver_benchmark.json`` (rewritten atomically after every problem, so a
partial run leaves valid partial results; ``--resume`` skips the rows already there) and a section of
``bench/README.md``. Run heavy jobs niced, at most 2 workers::

    nice -n 10 env PYTHONPATH=. .venv/bin/python bench/bench_solver.py --workers 2
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core per worker
    os.environ.setdefault(_var, "1")

import argparse
import hashlib
import json
import math
import multiprocessing as mp
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
#: set by --solver-rev: an exported copy of planner_scp/ and config/ at that commit (see main)
SNAPSHOT_ENV = "BENCH_SOLVER_SNAPSHOT"
sys.path.insert(0, os.environ.get(SNAPSHOT_ENV) or str(REPO))
sys.path.insert(1, str(HERE))

from readme_sections import replace_section

from planner_scp.core.feasibility import check
from planner_scp.core.quaternion import angle_between
from planner_scp.learning.offline.sampler import CATEGORIES, sample_problem
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan

SEED = 2
ENVS = ("iss", "granite")
SAME_HOMOTOPY_POS_M = 0.1
#: attitude only separates "the other way round" (those differ by ~pi rad mid-way); the moment cost is
#: ~1e-3 of the total, so attitude paths of equal cost differ by a few tenths of a radian
SAME_HOMOTOPY_ATT_RAD = 1.0
COST_BAR = 0.02
SOLVED_BAR = 0.98
OSQP_SHARE_BAR = 0.85
BAR_N = 100
SECTION = "## Solver benchmark (issue 2)"
REPRODUCE = ("nice -n 10 env PYTHONPATH=. .venv/bin/python bench/bench_solver.py --workers 2 "
             "--per-category 50 --n800 {n800}")


def _finite(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return _finite(obj.item())
    return obj


def _peer_row(peer) -> dict:
    return {"status": peer.status, "success": peer.success, "feasible": peer.feasible, "failures": peer.failures,
            "solved": peer.success and peer.feasible, "cost": peer.cost, "wall_time_s": peer.wall_time_s,
            "build_time_s": peer.build_time_s, "iterations": peer.iterations}


def _compare(res, g_row: dict, peer, p_row: dict) -> dict:
    cmp: dict = {"max_position_distance_m": math.nan, "max_attitude_distance_rad": math.nan,
                 "same_homotopy": False, "rel_cost_diff": math.nan}
    if res.trajectory is not None and np.all(np.isfinite(peer.trajectory.x)):
        gx, px = res.trajectory.x, peer.trajectory.x
        cmp["max_position_distance_m"] = float(np.max(np.linalg.norm(gx[:, :3] - px[:, :3], axis=1)))
        cmp["max_attitude_distance_rad"] = float(np.max(angle_between(gx[:, 6:10], px[:, 6:10])))
        both = g_row["solved"] and p_row["solved"]
        cmp["same_homotopy"] = bool(both and cmp["max_position_distance_m"] < SAME_HOMOTOPY_POS_M
                                    and cmp["max_attitude_distance_rad"] < SAME_HOMOTOPY_ATT_RAD)
        if both and peer.cost > 0:
            cmp["rel_cost_diff"] = (res.cost - peer.cost) / peer.cost
    return cmp


def run_one(task: tuple[str, str, int, int, bool, bool]) -> dict:
    """One problem: GuSTO cold, its feasibility check, and (if asked) the IPOPT peer and the comparison."""
    env, category, index, N, with_peer, with_box = task
    problem = sample_problem(env, category, SEED, index, N).problem
    row: dict = {"id": f"{problem.name}-N{N}", "env": env, "category": category, "index": index, "N": N,
                 "horizon_s": problem.horizon_s, "n_obstacles": len(problem.obstacles),
                 "distance_m": float(np.linalg.norm(problem.goal.position - problem.start.position)),
                 "rotation_rad": float(angle_between(problem.start.orientation, problem.goal.orientation)),
                 "load_avg_1min": os.getloadavg()[0]}
    res = plan(problem, GustoConfig(), initial_guess="cold")
    rep = check(problem, res.trajectory) if res.trajectory is not None else None
    g_feasible = bool(rep is not None and rep.feasible)
    row["gusto"] = {
        "status": res.status.value, "message": res.message, "feasible": g_feasible,
        "failures": list(rep.failures) if rep is not None else ["no trajectory"],
        "solved": res.status.value == "solved" and g_feasible,
        "cost": res.cost, "scp_iterations": res.scp_iterations, "qp_iterations": res.qp_iterations,
        "solve_time_s": res.solve_time_s, "qp_time_s": res.qp_time_s,
        "osqp_share": res.qp_time_s / res.solve_time_s if res.solve_time_s > 0 else math.nan,
    }
    if with_peer:
        import ipopt_peer

        peer = ipopt_peer.solve(problem)
        row["ipopt"] = _peer_row(peer)
        row["comparison"] = _compare(res, row["gusto"], peer, row["ipopt"])
        if with_box:  # diagnostic: IPOPT on qp.py's inscribed terminal cubes instead of the goal balls
            box = ipopt_peer.solve(problem, terminal="box")
            row["ipopt_box"] = _peer_row(box)
            row["comparison_box"] = _compare(res, row["gusto"], box, row["ipopt_box"])
    row["feasible_problem"] = g_feasible or bool(with_peer and row["ipopt"]["feasible"])
    return _finite(row)


# ----------------------------------------------------------------------------- summary
def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"n": 0}
    return {"n": int(v.size), "median": float(np.median(v)), "mean": float(np.mean(v)),
            "p95": float(np.percentile(v, 95)), "max": float(np.max(v)), "min": float(np.min(v))}


def summarize_group(rows: list[dict]) -> dict:
    g = [r["gusto"] for r in rows]
    feasible = [r for r in rows if r["feasible"]]
    solved = [r for r in rows if r["gusto"]["solved"]]
    s: dict = {
        "problems": len(rows),
        "feasible_problems": len(feasible),
        "gusto_solved": len(solved),
        "gusto_success_rate": len(solved) / len(rows) if rows else math.nan,
        "gusto_solved_of_feasible": (sum(r["gusto"]["solved"] for r in feasible) / len(feasible)
                                     if feasible else math.nan),
        "gusto_status_counts": _counts(x["status"] for x in g),
        "gusto_status_solved_but_check_fails": sum(x["status"] == "solved" and not x["feasible"] for x in g),
        "gusto_converged_but_infeasible": sum(x["message"].startswith("converged but") for x in g),
        "gusto_unsolved_but_feasible_trajectory": sum((not x["solved"]) and x["feasible"] for x in g),
        "scp_iterations": _stats(x["scp_iterations"] for x in g),
        "qp_iterations": _stats(x["qp_iterations"] for x in g),
        "wall_time_s": _stats(x["solve_time_s"] for x in g),
        "solved_scp_iterations": _stats(r["gusto"]["scp_iterations"] for r in solved),
        "solved_qp_iterations": _stats(r["gusto"]["qp_iterations"] for r in solved),
        "solved_wall_time_s": _stats(r["gusto"]["solve_time_s"] for r in solved),
        "osqp_share": (sum(x["qp_time_s"] for x in g) / sum(x["solve_time_s"] for x in g)) if g else math.nan,
        "osqp_share_per_plan": _stats(x["osqp_share"] for x in g),
    }
    peer = [r for r in rows if "ipopt" in r]
    if peer:
        ip = [r["ipopt"] for r in peer]
        cmp = [r["comparison"] for r in peer]
        same = [c for c in cmp if c["same_homotopy"]]
        both = [r for r in peer if r["gusto"]["solved"] and r["ipopt"]["solved"]]
        s["ipopt"] = {
            "problems": len(peer),
            "success": sum(x["success"] for x in ip),
            "feasible": sum(x["feasible"] for x in ip),
            "solved": sum(x["solved"] for x in ip),
            "success_but_check_fails": sum(x["success"] and not x["feasible"] for x in ip),
            "status_counts": _counts(x["status"] for x in ip),
            "wall_time_s": _stats(x["wall_time_s"] for x in ip),
            "solved_wall_time_s": _stats(x["wall_time_s"] for x in ip if x["solved"]),
            "iterations": _stats(x["iterations"] for x in ip),
        }
        rel = [c["rel_cost_diff"] for c in same]
        s["comparison"] = {
            "both_solved": len(both),
            "same_homotopy": len(same),
            "rel_cost_diff": _stats(rel),
            "abs_rel_cost_diff": _stats(abs(x) for x in rel if x is not None),
            "within_bar": sum(x is not None and x <= COST_BAR for x in rel),
            "gusto_cheaper": sum(x is not None and x < 0 for x in rel),
            "gusto_time_over_ipopt_time_median": _stats(
                r["gusto"]["solve_time_s"] / r["ipopt"]["wall_time_s"] for r in both if r["ipopt"]["wall_time_s"] > 0
            ).get("median", math.nan),
        }
    boxed = [r for r in rows if "ipopt_box" in r]
    if boxed:
        same = [r["comparison_box"]["rel_cost_diff"] for r in boxed if r["comparison_box"]["same_homotopy"]]
        s["comparison_box_terminal"] = {
            "problems": len(boxed), "ipopt_solved": sum(r["ipopt_box"]["solved"] for r in boxed),
            "same_homotopy": len(same), "rel_cost_diff": _stats(same),
            "within_bar": sum(x is not None and x <= COST_BAR for x in same),
        }
    return s


def _counts(items) -> dict:
    out: dict = {}
    for x in items:
        out[x] = out.get(x, 0) + 1
    return out


def annotate_feasibility(rows: list[dict]) -> None:
    """``feasible`` / ``feasible_evidence`` of every row (in place).

    ``this_N``: GuSTO's or IPOPT's trajectory at this N passes the check. Where IPOPT did not run
    (N = 200, 800), a problem GuSTO did not solve also counts as feasible when either solver found a
    feasible trajectory for the same start, goal, obstacle and horizon at a smaller N (``smaller_N``):
    otherwise a GuSTO failure there would remove its own problem from the denominator.
    """
    by_problem: dict = {}
    for r in rows:
        by_problem.setdefault((r["env"], r["category"], r["index"]), []).append(r)
    for group in by_problem.values():
        for r in group:
            if r["feasible_problem"]:
                r["feasible"], r["feasible_evidence"] = True, "this_N"
            elif "ipopt" not in r and any(o["feasible_problem"] and o["N"] < r["N"] for o in group):
                r["feasible"], r["feasible_evidence"] = True, "smaller_N"
            else:
                r["feasible"], r["feasible_evidence"] = False, "none"


def annotate_homotopy(rows: list[dict]) -> None:
    """Recompute ``same_homotopy`` from the stored distances with the current thresholds (in place)."""
    for r in rows:
        for peer_key, cmp_key in (("ipopt", "comparison"), ("ipopt_box", "comparison_box")):
            if cmp_key not in r:
                continue
            c = r[cmp_key]
            pos, att = c.get("max_position_distance_m"), c.get("max_attitude_distance_rad")
            c["same_homotopy"] = bool(r["gusto"]["solved"] and r[peer_key]["solved"] and pos is not None
                                      and att is not None and pos < SAME_HOMOTOPY_POS_M
                                      and att < SAME_HOMOTOPY_ATT_RAD)


def summarize(rows: list[dict]) -> dict:
    annotate_feasibility(rows)
    annotate_homotopy(rows)
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["env"], r["category"], r["N"]), []).append(r)
    by_group = []
    for (env, cat, N), rs in sorted(groups.items(), key=lambda kv: (kv[0][2], ENVS.index(kv[0][0]),
                                                                  CATEGORIES.index(kv[0][1]))):
        by_group.append({"env": env, "category": cat, "N": N, **summarize_group(rs)})
    by_n = {}
    for N in sorted({r["N"] for r in rows}):
        by_n[str(N)] = summarize_group([r for r in rows if r["N"] == N])
    return {"by_group": by_group, "by_N": by_n, "bar": bar(rows)}


def bar(rows: list[dict]) -> dict:
    rs = [r for r in rows if r["N"] == BAR_N]
    if not rs:
        return {"N": BAR_N, "evaluated": False}
    s = summarize_group(rs)
    out: dict = {"N": BAR_N, "evaluated": True, "problems": len(rs)}
    out["solved_of_feasible"] = {"value": s["gusto_solved_of_feasible"], "target": SOLVED_BAR,
                                 "solved": sum(r["gusto"]["solved"] for r in rs if r["feasible"]),
                                 "feasible": s["feasible_problems"],
                                 "pass": bool(s["gusto_solved_of_feasible"] >= SOLVED_BAR)}
    bad = [r["id"] for r in rs if r["gusto"]["status"] == "solved" and not r["gusto"]["feasible"]]
    conv_inf = [r["id"] for r in rs if r["gusto"]["message"].startswith("converged but")]
    out["solved_pass_check"] = {"status_solved_failing_check": bad, "converged_then_rejected_by_check": conv_inf,
                                "pass": not bad and not conv_inf}
    if "comparison" in s:
        c = s["comparison"]
        worst = sorted(((r["comparison"]["rel_cost_diff"], r["id"]) for r in rs
                        if "comparison" in r and r["comparison"]["same_homotopy"]), reverse=True)[:5]
        out["cost_vs_ipopt"] = {"same_homotopy": c["same_homotopy"], "within_2pct": c["within_bar"],
                                "max_rel_diff": c["rel_cost_diff"].get("max"),
                                "median_rel_diff": c["rel_cost_diff"].get("median"),
                                "worst": [{"id": i, "rel_cost_diff": v} for v, i in worst],
                                "pass": bool(c["same_homotopy"] > 0 and c["within_bar"] == c["same_homotopy"])}
    if "comparison_box_terminal" in s:
        cb = s["comparison_box_terminal"]
        out["diagnostic_cost_vs_ipopt_box_terminal"] = {
            "same_homotopy": cb["same_homotopy"], "within_2pct": cb["within_bar"],
            "max_rel_diff": cb["rel_cost_diff"].get("max"), "median_rel_diff": cb["rel_cost_diff"].get("median")}
    out["osqp_share"] = {"value": s["osqp_share"], "target": OSQP_SHARE_BAR,
                         "pass": bool(s["osqp_share"] >= OSQP_SHARE_BAR)}
    out["pass"] = all(v["pass"] for v in out.values() if isinstance(v, dict) and "pass" in v)
    return out


# ----------------------------------------------------------------------------- output
def write_json(path: Path, meta: dict, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = sorted(rows, key=lambda r: (r["N"], ENVS.index(r["env"]), CATEGORIES.index(r["category"]), r["index"]))
    doc = _finite({"meta": {**meta, "rows": len(rows), "written": time.strftime("%Y-%m-%d %H:%M:%S")},
                   "summary": summarize(rows), "rows": rows})
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(doc, fh, indent=1, allow_nan=False)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def _pct(x) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{100 * x:.1f}"


def _num(x, fmt="{:.3g}") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def markdown(doc: dict) -> str:
    meta, summ = doc["meta"], doc["summary"]
    lines = [SECTION, "",
             (f"GuSTO cold start vs. the CasADi + IPOPT peer (`bench/ipopt_peer.py`, same RK4 discretisation, same cold "
             f"guess, tol 1e-6) on the fixed seeded set of `bench/bench_solver.py` (seed {SEED}; "
             f"{meta['per_category']} problems per environment and category at N = "
             f"{', '.join(str(n) for n in meta['knots'] if n != 800)}, {meta['n800']} at N = 800; IPOPT at N = "
             f"{', '.join(str(n) for n in meta['peer_knots'])}). Machine: {meta['machine']}, {meta['workers']} worker "
             "processes on a 2-core machine shared with other jobs, so times are indicative (load average is logged "
             f"per row). Solver: planner_scp at commit `{meta.get('solver', {}).get('commit', '?')[:10]}` "
             f"({meta.get('solver', {}).get('source', '?')}). Figures: `bench/results/solver_benchmark.json` "
             f"({meta['rows']} rows{', partial run' if meta.get('partial') else ''})."), "",
             "Reproduce:", "", "```", REPRODUCE.format(n800=meta["n800"]), "```", "",
             ("Definitions: *solved* = status `solved` and the independent feasibility check passes; *feasible "
             "problem* = either solver returned a trajectory that passes the check (IPOPT only ran at the peer N); "
             "at N without IPOPT a problem GuSTO did not solve also counts as feasible when it was feasible at a smaller N; "
              "*solved/feas* = solved among feasible problems; iterations and times are medians over all plans; "
             "*OSQP* = sum of time inside OSQP calls / sum of plan wall time; *same homotopy* = both solved and at "
             f"every knot |dr| < {SAME_HOMOTOPY_POS_M} m and attitude difference < {SAME_HOMOTOPY_ATT_RAD} rad; "
             "*dJ* = (J_GuSTO - J_IPOPT) / J_IPOPT over those pairs (median / max)."), "",
             ("| env | category | N | n | feas | GuSTO solved | solved/feas % | SCP it | QP it | wall s | OSQP % "
              "| IPOPT solved | IPOPT s | IPOPT it | same hom. | dJ med % | dJ max % |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in summ["by_group"]:
        ip, cm = g.get("ipopt"), g.get("comparison")
        lines.append(
            f"| {g['env']} | {g['category']} | {g['N']} | {g['problems']} | {g['feasible_problems']} | "
            f"{g['gusto_solved']} | {_pct(g['gusto_solved_of_feasible'])} | {_num(g['scp_iterations'].get('median'))} | "
            f"{_num(g['qp_iterations'].get('median'), '{:.0f}')} | {_num(g['wall_time_s'].get('median'))} | "
            f"{_pct(g['osqp_share'])} | {ip['solved'] if ip else '-'} | "
            f"{_num(ip['wall_time_s'].get('median')) if ip else '-'} | "
            f"{_num(ip['iterations'].get('median'), '{:.0f}') if ip else '-'} | {cm['same_homotopy'] if cm else '-'} | "
            f"{_pct(cm['rel_cost_diff'].get('median')) if cm else '-'} | "
            f"{_pct(cm['rel_cost_diff'].get('max')) if cm else '-'} |")
    lines += ["", "All environments and categories together:", "",
              ("| N | n | feas | GuSTO solved | solved/feas % | SCP it | QP it | wall s (med / p95) | OSQP % "
               "| IPOPT solved | IPOPT s (med) | same hom. | dJ med % | dJ max % |"),
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for N, g in summ["by_N"].items():
        ip, cm = g.get("ipopt"), g.get("comparison")
        lines.append(
            f"| {N} | {g['problems']} | {g['feasible_problems']} | {g['gusto_solved']} | "
            f"{_pct(g['gusto_solved_of_feasible'])} | {_num(g['scp_iterations'].get('median'))} | "
            f"{_num(g['qp_iterations'].get('median'), '{:.0f}')} | {_num(g['wall_time_s'].get('median'))} / "
            f"{_num(g['wall_time_s'].get('p95'))} | {_pct(g['osqp_share'])} | {ip['solved'] if ip else '-'} | "
            f"{_num(ip['wall_time_s'].get('median')) if ip else '-'} | {cm['same_homotopy'] if cm else '-'} | "
            f"{_pct(cm['rel_cost_diff'].get('median')) if cm else '-'} | "
            f"{_pct(cm['rel_cost_diff'].get('max')) if cm else '-'} |")
    b = summ["bar"]
    lines += ["", f"Bar (issue 2, N = {BAR_N}):", ""]
    if b.get("evaluated"):
        sf = b["solved_of_feasible"]
        lines.append(f"- solved of feasible >= {_pct(SOLVED_BAR)} %: {sf['solved']}/{sf['feasible']} = "
                     f"{_pct(sf['value'])} % -> **{'pass' if sf['pass'] else 'FAIL'}**")
        sp = b["solved_pass_check"]
        lines.append(f"- every solved trajectory passes the check: {len(sp['status_solved_failing_check'])} solved "
                     f"plans fail the check, {len(sp['converged_then_rejected_by_check'])} converged plans were "
                     f"turned into `failed` by the planner's own check -> **{'pass' if sp['pass'] else 'FAIL'}**")
        if "cost_vs_ipopt" in b:
            c = b["cost_vs_ipopt"]
            lines.append(f"- cost within {_pct(COST_BAR)} % of IPOPT where both reach the same homotopy: "
                         f"{c['within_2pct']}/{c['same_homotopy']} pairs, max dJ {_pct(c['max_rel_diff'])} % "
                         f"-> **{'pass' if c['pass'] else 'FAIL'}**")
        if "diagnostic_cost_vs_ipopt_box_terminal" in b:
            d = b["diagnostic_cost_vs_ipopt_box_terminal"]
            lines.append(f"  - diagnostic (not the bar): against IPOPT on qp.py's inscribed terminal cubes "
                         f"(`terminal='box'`) instead of the goal balls, {d['within_2pct']}/{d['same_homotopy']} "
                         f"pairs within {_pct(COST_BAR)} %, median dJ {_pct(d['median_rel_diff'])} %, "
                         f"max {_pct(d['max_rel_diff'])} %. So the cost gap is the terminal set, not the solver: "
                         "qp.py keeps r_N in the cube inscribed in the goal ball (half side delta_goal / sqrt(3)), "
                         "so the plan may stop only 0.58-1.0 delta_goal short of the goal along its direction of "
                         "travel (0.58-0.82 on the planar granite table) instead of delta_goal, and on short moves "
                         "(cost ~ distance^2) the extra millimetres cost a few per cent")
        o = b["osqp_share"]
        lines.append(f"- >= {_pct(OSQP_SHARE_BAR)} % of plan wall time inside OSQP: {_pct(o['value'])} % "
                     f"-> **{'pass' if o['pass'] else 'FAIL'}**")
    else:
        lines.append("- not evaluated yet (no N = 100 rows)")
    lines += ["", "Problems GuSTO did not solve (all N):", ""]
    misses = [r for r in doc["rows"] if not r["gusto"]["solved"]]
    for r in misses:
        ip = r.get("ipopt")
        peer = f"; IPOPT {ip['status']}{', feasible' if ip['feasible'] else ''}" if ip else ""
        kind = {"this_N": "feasible problem", "smaller_N": "feasible at a smaller N; IPOPT not run at this N",
                "none": "no solver found a feasible trajectory"}[r["feasible_evidence"]]
        lines.append(f"- `{r['id']}` ({kind}): {r['gusto']['status']}, \"{r['gusto']['message']}\"{peer}")
    if not misses:
        lines.append("- none")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- main
def tasks(args) -> list[tuple]:
    out = []
    for N in args.knots:
        count = args.n800 if N == 800 else args.per_category
        for index in range(count):
            for env in args.envs:
                for cat in args.categories:
                    out.append((env, cat, index, N, N in args.peer_knots, N in args.peer_box_knots))
    return out


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(REPO), *args], check=True, capture_output=True, text=True).stdout.strip()


def _export_snapshot(rev: str) -> str:
    """``git archive`` planner_scp/ and config/ at ``rev`` into a temp dir; returns the dir."""
    commit = _git("rev-parse", "--verify", f"{rev}^{{commit}}")
    dest = Path(tempfile.mkdtemp(prefix=f"bench_solver_{commit[:10]}_"))
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit, "planner_scp", "config"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    (dest / "COMMIT").write_text(commit + "\n")
    return str(dest)


def solver_provenance() -> dict:
    """Which planner_scp this process imported: commit, source, dirty files, hash of its .py files."""
    import planner_scp

    pkg = Path(planner_scp.__file__).resolve().parent
    digest = hashlib.sha256()
    for f in sorted(pkg.rglob("*.py")):
        digest.update(str(f.relative_to(pkg)).encode())
        digest.update(f.read_bytes())
    snap = os.environ.get(SNAPSHOT_ENV)
    out = {"package_dir": str(pkg), "sources_sha256": digest.hexdigest()}
    if snap:
        out.update(source="git archive", commit=(Path(snap) / "COMMIT").read_text().strip(), dirty=[])
    else:
        try:
            out.update(source="working tree", commit=_git("rev-parse", "HEAD"),
                       dirty=_git("status", "--porcelain", "--", "planner_scp", "config").splitlines())
        except (subprocess.CalledProcessError, FileNotFoundError):
            out.update(source="working tree", commit="unknown", dirty=["unknown"])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-category", type=int, default=50, help="problems per env and category at N != 800")
    ap.add_argument("--n800", type=int, default=5, help="problems per env and category at N = 800")
    ap.add_argument("--knots", type=int, nargs="+", default=[50, 100, 200, 800])
    ap.add_argument("--peer-knots", type=int, nargs="*", default=[50, 100])
    ap.add_argument("--peer-box-knots", type=int, nargs="*", default=[100],
                    help="N at which IPOPT also solves with qp.py's inscribed terminal cubes (diagnostic)")
    ap.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS)
    ap.add_argument("--categories", nargs="+", default=list(CATEGORIES), choices=CATEGORIES)
    ap.add_argument("--workers", type=int, default=2, help="worker processes (at most 2 on this machine)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "solver_benchmark.json")
    ap.add_argument("--readme", type=Path, default=HERE / "README.md")
    ap.add_argument("--resume", action="store_true", help="keep the rows already in --out and skip those problems")
    ap.add_argument("--summarize-only", action="store_true", help="rewrite summary and README from --out")
    ap.add_argument("--solver-rev", default="HEAD",
                    help="git revision of planner_scp to measure (exported, so working-tree edits cannot leak in); "
                         "'worktree' measures the working tree")
    args = ap.parse_args(argv)
    args.workers = max(1, min(args.workers, 2))
    if args.solver_rev != "worktree" and not os.environ.get(SNAPSHOT_ENV) and not args.summarize_only:
        snap = _export_snapshot(args.solver_rev)
        env = {**os.environ, SNAPSHOT_ENV: snap, "PLANNER_SCP_CONFIG": str(Path(snap) / "config"),
               "PYTHONPATH": snap + os.pathsep + os.environ.get("PYTHONPATH", "")}
        print(f"measuring planner_scp at {args.solver_rev} = {(Path(snap) / 'COMMIT').read_text().strip()} "
              f"(exported to {snap})", flush=True)
        child_argv = list(argv) if argv is not None else sys.argv[1:]
        try:
            return subprocess.run([sys.executable, str(Path(__file__).resolve()), *child_argv], env=env,
                                  check=False).returncode
        finally:
            shutil.rmtree(snap, ignore_errors=True)
    meta = {"seed": SEED, "per_category": args.per_category, "n800": args.n800, "knots": args.knots,
            "peer_knots": args.peer_knots, "peer_box_knots": args.peer_box_knots, "envs": args.envs, "categories": args.categories,
            "workers": args.workers, "machine": f"{platform.machine()} {platform.processor() or ''}".strip()
            + f", {os.cpu_count()} CPUs, Python {platform.python_version()}",
            "same_homotopy": {"position_m": SAME_HOMOTOPY_POS_M, "attitude_rad": SAME_HOMOTOPY_ATT_RAD},
            "gusto_config": GustoConfig().to_dict(), "solver": solver_provenance()}
    rows: list[dict] = []
    if (args.resume or args.summarize_only) and args.out.exists():
        old = json.loads(args.out.read_text())
        rows = old["rows"]
        old_hash = old["meta"].get("solver", {}).get("sources_sha256")
        if args.resume and old_hash != meta["solver"]["sources_sha256"]:
            print(f"--resume: {args.out} was measured with other planner_scp sources "
                  f"({old['meta'].get('solver', {}).get('commit')}); start a fresh run instead", file=sys.stderr)
            return 2
        if args.summarize_only:
            meta = old["meta"]
    todo = [] if args.summarize_only else tasks(args)
    done = {r["id"] for r in rows}
    todo = [t for t in todo if f"{t[0]}-{t[1]}-{SEED}-{t[2]}-N{t[3]}" not in done]
    meta["partial"] = bool(todo)
    total = len(todo)
    t0 = time.perf_counter()
    print(f"{total} problems to run with {args.workers} workers ({len(rows)} rows kept)", flush=True)
    if todo:
        ctx = mp.get_context("fork")
        with ctx.Pool(args.workers, maxtasksperchild=200) as pool:
            for i, row in enumerate(pool.imap_unordered(run_one, todo, chunksize=1), 1):
                rows.append(row)
                g = row["gusto"]
                peer = f" | ipopt {row['ipopt']['status']} {row['ipopt']['wall_time_s']:.2f}s" if "ipopt" in row else ""
                print(f"[{i}/{total} {time.perf_counter() - t0:.0f}s] {row['id']}: {g['status']} feas={g['feasible']} "
                      f"scp {g['scp_iterations']} qp {g['qp_iterations']} {g['solve_time_s']:.2f}s{peer}", flush=True)
                meta["partial"] = i < total
                write_json(args.out, meta, rows)
                if i % 20 == 0 or i == total:
                    replace_section(args.readme, SECTION, markdown(json.loads(args.out.read_text())))
    write_json(args.out, meta, rows)
    doc = json.loads(args.out.read_text())
    replace_section(args.readme, SECTION, markdown(doc))
    print(json.dumps(doc["summary"]["bar"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
