"""The paper's Table I, measured: paired cold vs warm (vs oracle) solves of a held-out seeded test set.

For every test problem (``sampler.sample_problem(env, category, seed, index)`` with a seed the
training set does not use) the same worker solves, in turn:

* ``cold``   the straight-line guess, with the solver's default dual warm start;
* ``cold_flight`` (optional) the straight line as flown: zero duals for the first QP and OSQP's own
  iterate across linearisations (``dual_warm_start`` and ``dual_restart`` off);
* ``warm``   the learned guess ``nn`` (the shipped model, or ``model=``);
* ``warm_primal`` (optional) the learned guess with zero duals for the first QP (``dual_warm_start``
  off): what the dual estimate of the guess adds;
* ``oracle`` warm start from the problem's *own converged cold solution*: the best any warm
  start can do with this solver; only where cold converged, so its comparison with cold is over
  those instances;
* ``fit``    (optional) warm start from the cubic fit of that solution replayed like the network's
  output: the best any cubic predictor can do; the gap warm -> fit is the learning error, the gap
  fit -> oracle the cost of the cubic representation;
* ``prior``  (optional) the analytic guess (rest-to-rest motion plus a detour around the box) the network's output is a residual on
  (:func:`planner_scp.learning.runtime.targets.prior_coefficients`), replayed the same way: what the
  network adds beyond it is the gap prior -> warm;
* ``auto``   (optional, issue 6) the ``auto`` guess (:mod:`planner_scp.guesses.auto`: the best-scoring
  of the network's guess, the geometric path and the straight line), with the same model as
  ``warm``; the row records which candidate it chose;
* ``nn_set`` (optional, issue 6) the shipped obstacle-set model's guess
  (:mod:`planner_scp.learning.runtime.set_model`), every obstacle an input.

The test set is the sampler's four categories in each environment plus, on the ISS, issue 6's
harder sets (``sampler.HARD_CATEGORIES``: an obstacle on the straight line, two and three
obstacles, long JEM traverses). Every method is compared with ``cold`` (same solver settings);
``warm`` is also compared with ``cold_flight`` (the paper's baseline). ``solver`` overrides apply
to all methods (the two ablations then switch their flags off on top).

Results are paired per instance. Per environment and category (and both environments pooled) the
summary gives mean and median optimal cost, SCP iterations, QP (OSQP ADMM) iterations and run
time per method; the reduction of the mean (``1 - mean(warm)/mean(cold)``) with a paired
bootstrap 95 % CI; the per-instance reduction distribution (mean with a t interval, median,
deciles); the share of instances where warm needs more QP iterations than cold (Wilson 95 % CI);
the cost change over instances both solved; and the share of QP iterations spent in the first
SCP iteration. Per-instance rows are written in shards as they finish, so a killed evaluation
resumes; ``results.json``, ``instances.csv`` and ``table.md`` are rewritten at the end.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner_scp.core.atomic import atomic_open
from planner_scp.core.errors import ProblemError
from planner_scp.core.result import json_safe
from planner_scp.files.resources import PACKAGE_DIR
from planner_scp.learning.offline.dataset import SLUGS
from planner_scp.learning.offline.parallel import map_unordered
from planner_scp.learning.offline.sampler import CATEGORIES, HARD_CATEGORIES, HARD_ENVIRONMENT

METHODS = ("cold", "cold_flight", "warm", "warm_primal", "prior", "fit", "oracle", "auto", "nn_set")
#: solver flags of the ablation methods, on top of the evaluation's solver settings
ABLATIONS = {"cold_flight": {"dual_warm_start": False, "dual_restart": False}, "warm_primal": {"dual_warm_start": False}}
METRICS = ("cost", "scp_iterations", "qp_iterations", "newton_steps", "solve_time_s")
#: the paper's flight Table I (cold -> warm), for the report
PAPER_TABLE_I = {
    "TransOnly": {"cost": (0.6311, 0.6326), "qp_iterations": (2096, 2357), "solve_time_s": (8.3, 8.9)},
    "Trans+RotOnly": {"cost": (0.0025, 0.0024), "qp_iterations": (634, 254), "solve_time_s": (2.6, 1.1)},
    "Obs_Seen": {"cost": (0.5700, 0.3902), "qp_iterations": (4182, 2106), "solve_time_s": (14.3, 7.0)},
    "Obs_OOD": {"cost": (0.5844, 0.6529), "qp_iterations": (2855, 3065), "solve_time_s": (11.2, 12.7)},
}
#: issue 3's bar on the in-distribution categories
BAR = {"Trans+RotOnly": 0.60, "Obs_Seen": 0.50}
BAR_COST = 0.01
BAR_TRANS_ONLY_WORSE = 0.05
#: issue 6's bar for ``auto``: never worse than cold by more than 5 % QP iterations on more than 5 % of the
#: instances of any set; Obs_OOD mean cut by >= 30 %; in distribution within 5 points of ``warm``'s cut
AUTO_WORSE_MARGIN = 0.05
AUTO_WORSE_SHARE = 0.05
AUTO_OOD_CUT = 0.30
AUTO_IN_DISTRIBUTION_SLACK = 0.05
IN_DISTRIBUTION = ("TransOnly", "Trans+RotOnly", "Obs_Seen")


@dataclass(frozen=True)
class EvalConfig:
    """Which test set, at which N, with which model and solver settings."""

    environments: tuple[str, ...] = ("iss", "granite")
    categories: tuple[str, ...] = CATEGORIES + HARD_CATEGORIES  # the harder sets exist on the ISS only
    per_category: int = 100
    seed: int = 1000  # the training set uses seed 1
    num_knots: int = 40
    model: str | None = None  # model prefix; None: the shipped default
    solver: dict[str, Any] = field(default_factory=dict)  # GustoConfig overrides (same for all methods)
    oracle: bool = True
    fit_oracle: bool = True
    prior_baseline: bool = True
    ablations: bool = True  # cold_flight and warm_primal
    auto: bool = True  # the auto guess (issue 6)
    set_model: bool = True  # the shipped obstacle-set model, nn_set (issue 6)
    shard_size: int = 5
    bootstrap: int = 2000


@dataclass(frozen=True)
class EvalTask:
    environment: str
    category: str
    start: int
    stop: int

    @property
    def filename(self) -> str:
        return f"{self.environment}-{SLUGS[self.category]}-{self.start:06d}-{self.stop:06d}.json"


@dataclass
class EvalReport:
    directory: Path
    summary: dict[str, Any]
    markdown: str


# ----------------------------------------------------------------------------- solving (workers)

def _run(problem, config, guess) -> dict[str, Any]:
    from planner_scp.scp.gusto import plan

    res = plan(problem, config, initial_guess=guess)
    return {"status": res.status.value, "cost": float(res.cost) if math.isfinite(res.cost) else None,
            "scp_iterations": res.scp_iterations, "qp_iterations": res.qp_iterations,
            "newton_steps": res.newton_steps,
            "first_qp_iterations": res.history[0].qp_iterations if res.history else 0,
            "solve_time_s": res.solve_time_s, "qp_time_s": res.qp_time_s, "guess": res.initial_guess}, res


def evaluate_shard(task: EvalTask, config: EvalConfig) -> list[dict[str, Any]]:
    """Solve every problem of ``task`` with each method; one row per problem."""
    from planner_scp.learning.offline.sampler import sample_problem
    from planner_scp.learning.runtime import polyfit
    from planner_scp.learning.runtime.features import encode
    from planner_scp.learning.runtime.targets import prior_coefficients, to_normalised
    from planner_scp.learning.runtime.warm_start import load_cached, predict, provider, trajectory_from_coefficients
    from planner_scp.scp.config import GustoConfig

    solver = GustoConfig().with_overrides(config.solver, field_prefix="solver")
    model = load_cached(config.model)

    def nn(problem):
        return predict(problem, model)

    nn.__name__ = "nn"
    rows = []
    for index in range(task.start, task.stop):
        problem = sample_problem(task.environment, task.category, config.seed, index, config.num_knots).problem
        predict(problem, model)  # warm the caches so the timing below is one steady-state call
        t0 = time.perf_counter()
        predict(problem, model)
        inference = time.perf_counter() - t0
        row: dict[str, Any] = {"environment": task.environment, "category": task.category, "index": index,
                               "horizon_s": problem.horizon_s, "guess_time_s": inference}
        row["cold"], cold = _run(problem, solver, "cold")
        row["warm"], _ = _run(problem, solver, nn)
        if config.ablations:
            row["cold_flight"], _ = _run(problem, solver.with_overrides(ABLATIONS["cold_flight"]), "cold")
            row["warm_primal"], _ = _run(problem, solver.with_overrides(ABLATIONS["warm_primal"]), nn)
        features, sign = encode(problem)
        if config.prior_baseline:
            row["prior"], _ = _run(problem, solver, trajectory_from_coefficients(problem, prior_coefficients(features), sign))
        converged = cold.solved and cold.trajectory is not None  # oracle and fit need a converged solution
        if config.oracle and converged:
            row["oracle"], _ = _run(problem, solver, cold.trajectory)
        if config.fit_oracle and converged:
            robot = problem.robot
            xn, un = to_normalised(cold.trajectory.x, cold.trajectory.u, problem.start.position, sign,
                                   problem.horizon_s, robot.mass, robot.inertia)
            guess = trajectory_from_coefficients(problem, polyfit.fit(xn, un), sign)
            row["fit"], _ = _run(problem, solver, guess)
        if config.auto:
            row["auto"], _ = _run(problem, solver, provider("auto", config.model))
        if config.set_model:
            row["nn_set"], _ = _run(problem, solver, "nn_set")
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------- statistics

def _bootstrap_ratio(c: np.ndarray, w: np.ndarray, reps: int, rng: np.random.Generator) -> tuple[float, float]:
    """Paired bootstrap 95 % CI of ``1 - mean(w) / mean(c)``."""
    if c.size < 2:
        return math.nan, math.nan
    idx = rng.integers(0, c.size, size=(reps, c.size))
    stat = 1.0 - w[idx].mean(axis=1) / np.maximum(c[idx].mean(axis=1), 1e-300)
    lo, hi = np.percentile(stat, [2.5, 97.5])
    return float(lo), float(hi)


def _t_interval(a: np.ndarray) -> tuple[float, float, float]:
    from scipy import stats

    if a.size < 2:
        return float(a.mean()) if a.size else math.nan, math.nan, math.nan
    mean, sem = float(a.mean()), float(a.std(ddof=1) / math.sqrt(a.size))
    h = float(stats.t.ppf(0.975, a.size - 1)) * sem
    return mean, mean - h, mean + h


def _wilson(k: int, n: int) -> tuple[float, float]:
    if n == 0:
        return math.nan, math.nan
    z = 1.959963984540054
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def _values(rows: list[dict], method: str, metric: str) -> np.ndarray:
    return np.array([r[method][metric] if r.get(method) and r[method].get(metric) is not None else np.nan
                     for r in rows], dtype=float)


def _solved(rows: list[dict], method: str) -> np.ndarray:
    return np.array([bool(r.get(method)) and r[method]["status"] == "solved" for r in rows])


def compare(rows: list[dict], method: str, reps: int, seed: int = 0, baseline: str = "cold") -> dict[str, Any]:
    """``method`` against ``baseline`` on the instances the baseline solved.

    An instance the baseline fails (an infeasible sample, or one it runs out of SCP iterations on)
    says nothing about what a warm start saves, and its capped iteration count would dominate the
    mean; instances where only ``method`` fails stay in, with their iterations, and count as worse
    than the baseline whatever their iterations (a plan that fails where cold succeeds is no saving).
    The reduction over all instances is kept as ``reduction_of_mean_all_instances``.
    """
    rng = np.random.default_rng(seed)
    paired = np.array([bool(r.get(method)) and bool(r.get(baseline)) for r in rows])
    have = paired & _solved(rows, baseline)
    out: dict[str, Any] = {"instances": int(have.sum()), "baseline_failed": int(paired.sum() - have.sum())}
    if paired.any():
        every = [r for r, h in zip(rows, paired, strict=True) if h]
        c_all, w_all = _values(every, baseline, "qp_iterations"), _values(every, method, "qp_iterations")
        out["reduction_of_mean_all_instances"] = float(1.0 - w_all.mean() / max(c_all.mean(), 1e-300))
    sub = [r for r, h in zip(rows, have, strict=True) if h]
    if not sub:
        return out
    failed = ~_solved(sub, method)
    for metric in ("qp_iterations", "scp_iterations", "solve_time_s"):
        c, w = _values(sub, baseline, metric), _values(sub, method, metric)
        per = 1.0 - w / np.maximum(c, 1e-300)
        mean, lo, hi = _t_interval(per)
        blo, bhi = _bootstrap_ratio(c, w, reps, rng)
        worse = int(np.sum((w > c) | failed))
        wl, wh = _wilson(worse, len(c))
        worse_margin = int(np.sum((w > (1.0 + AUTO_WORSE_MARGIN) * c) | failed))
        ml, mh = _wilson(worse_margin, len(c))
        out[metric] = {
            "reduction_of_mean": float(1.0 - w.mean() / max(c.mean(), 1e-300)), "reduction_of_mean_ci95": [blo, bhi],
            "per_instance_reduction": {"mean": mean, "mean_ci95": [lo, hi], "median": float(np.median(per)),
                                       "p10": float(np.percentile(per, 10)), "p25": float(np.percentile(per, 25)),
                                       "p75": float(np.percentile(per, 75)), "p90": float(np.percentile(per, 90)),
                                       "min": float(per.min()), "max": float(per.max())},
            "share_worse": worse / len(c), "share_worse_ci95": [wl, wh],
            "share_worse_5pct": worse_margin / len(c), "share_worse_5pct_ci95": [ml, mh],
        }
    both = _solved(sub, baseline) & _solved(sub, method)
    if both.any():
        c, w = _values(sub, baseline, "cost")[both], _values(sub, method, "cost")[both]
        idx = rng.integers(0, c.size, size=(reps, c.size))
        boot = w[idx].mean(axis=1) / c[idx].mean(axis=1) - 1.0
        rel = w / np.maximum(c, 1e-300) - 1.0
        out["cost_change"] = {"pairs_both_solved": int(both.sum()), "change_of_mean": float(w.mean() / c.mean() - 1.0),
                              "change_of_mean_ci95": [float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))],
                              "per_instance_median": float(np.median(rel)), "per_instance_max_abs": float(np.abs(rel).max())}
    return out


def describe(rows: list[dict], reps: int) -> dict[str, Any]:
    """Means, medians, solve counts and comparisons for one group of rows."""
    out: dict[str, Any] = {"instances": len(rows), "methods": {}}
    for method in METHODS:
        have = [r for r in rows if r.get(method)]
        if not have:
            continue
        solved = _solved(have, method)
        m: dict[str, Any] = {"runs": len(have), "solved": int(solved.sum())}
        for metric in METRICS:
            v = _values(have, method, metric)
            if metric == "cost":  # optimal cost: over the instances where cold and this method both solved
                v = v[solved & _solved(have, "cold")]
            m[metric] = {"mean": float(np.mean(v)) if v.size else math.nan,
                         "median": float(np.median(v)) if v.size else math.nan}
        first = _values(have, method, "first_qp_iterations")
        total = _values(have, method, "qp_iterations")
        m["first_scp_iteration_qp_share"] = float(np.sum(first) / max(np.sum(total), 1.0))
        m["mean_first_qp_iterations"] = float(np.mean(first))
        if method == "auto":  # which candidate auto started from
            picks = [str(r[method].get("guess", "?")).removeprefix("auto:") for r in have]
            m["picks"] = {k: picks.count(k) for k in sorted(set(picks))}
        out["methods"][method] = m
    out["vs_cold"] = {method: compare(rows, method, reps) for method in METHODS[1:] if any(r.get(method) for r in rows)}
    if any(r.get("cold_flight") for r in rows):
        out["vs_cold_flight"] = {"warm": compare(rows, "warm", reps, baseline="cold_flight")}
    guess = np.array([r["guess_time_s"] for r in rows])
    out["guess_time_ms"] = {"mean": float(guess.mean() * 1e3), "p95": float(np.percentile(guess, 95) * 1e3),
                            "max": float(guess.max() * 1e3)}
    return out


def summarise(rows: list[dict], config: EvalConfig) -> dict[str, Any]:
    """Per environment x category, per category pooled over environments, and the bar verdicts."""
    groups: dict[str, Any] = {}
    envs = sorted({r["environment"] for r in rows})
    cats = [c for c in config.categories if any(r["category"] == c for r in rows)]
    for cat in cats:
        for env in envs:
            sel = [r for r in rows if r["environment"] == env and r["category"] == cat]
            if sel:
                groups[f"{env}/{cat}"] = describe(sel, config.bootstrap)
        if sum(f"{env}/{cat}" in groups for env in envs) > 1:  # pooled only where several environments have it
            groups[f"all/{cat}"] = describe([r for r in rows if r["category"] == cat], config.bootstrap)
    return {"groups": groups, "bar": bar_verdicts(groups), "auto_bar": auto_bar_verdicts(groups),
            "oracle_check": oracle_check(rows)}


def oracle_check(rows: list[dict]) -> list[dict[str, Any]]:
    """Rows that beat the oracle: an evaluation error, not a result.

    The oracle starts from each problem's own converged solution, which the guess path hands to the
    solver unchanged, so no guess can need fewer QP iterations on average; a method that does shows a
    fault in the measuring path (a guess path that loses information, a solver setting that differs
    between rows), and every figure of the run is suspect. Compared per environment and category on the
    instances both ran.
    """
    out = []
    for env in sorted({r["environment"] for r in rows}):
        for cat in sorted({r["category"] for r in rows if r["environment"] == env}):
            sel = [r for r in rows if r["environment"] == env and r["category"] == cat and r.get("oracle")]
            for method in METHODS:
                if method == "oracle":
                    continue
                both = [r for r in sel if r.get(method)]
                if not both:
                    continue
                oracle = float(np.mean([r["oracle"]["qp_iterations"] for r in both]))
                other = float(np.mean([r[method]["qp_iterations"] for r in both]))
                if other < oracle:
                    out.append({"group": f"{env}/{cat}", "method": method, "instances": len(both),
                                "mean_qp_iterations": other, "oracle_mean_qp_iterations": oracle})
    return out


def bar_verdicts(groups: dict[str, Any]) -> dict[str, Any]:
    """Issue 3's bar, checked on every group it applies to (pooled and per environment).

    The verdict is against ``cold`` with the same solver settings (dual warm start included), so the
    reduction is what the learned guess adds; the reduction against the flight's cold start is
    reported beside it (``vs_cold_flight``).
    """
    out: dict[str, Any] = {}
    for key, g in groups.items():
        cat = key.split("/", 1)[1]
        warm = g.get("vs_cold", {}).get("warm")
        if not warm or "qp_iterations" not in warm:
            continue
        red = warm["qp_iterations"]["reduction_of_mean"]
        cost = warm.get("cost_change", {}).get("change_of_mean", math.nan)
        flight = g.get("vs_cold_flight", {}).get("warm", {}).get("qp_iterations", {}).get("reduction_of_mean", math.nan)
        if cat in BAR:
            out[key] = {"qp_reduction": red, "required": BAR[cat], "cost_change": cost, "vs_cold_flight": flight,
                        "pass": bool(red >= BAR[cat] and abs(cost) <= BAR_COST)}
        elif cat == "TransOnly":
            out[key] = {"qp_reduction": red, "required": -BAR_TRANS_ONLY_WORSE, "cost_change": cost,
                        "vs_cold_flight": flight, "pass": bool(red >= -BAR_TRANS_ONLY_WORSE)}
    return out


def auto_bar_verdicts(groups: dict[str, Any]) -> dict[str, Any]:
    """Issue 6's bar for ``auto`` against ``cold`` (same solver), on every group that ran it.

    Every group: at most ``AUTO_WORSE_SHARE`` of the instances more than ``AUTO_WORSE_MARGIN`` worse
    than cold. ``Obs_OOD``: the mean cut by at least ``AUTO_OOD_CUT``. In distribution: auto's cut
    at least ``warm``'s (issue 3's learned guess, same run) minus ``AUTO_IN_DISTRIBUTION_SLACK``.
    """
    out: dict[str, Any] = {}
    for key, g in groups.items():
        cat = key.split("/", 1)[1]
        auto = g.get("vs_cold", {}).get("auto", {}).get("qp_iterations")
        if not auto:
            continue
        red = auto["reduction_of_mean"]
        v: dict[str, Any] = {"qp_reduction": red, "share_worse_5pct": auto["share_worse_5pct"],
                             "share_worse_5pct_ci95": auto["share_worse_5pct_ci95"],
                             "never_worse_pass": bool(auto["share_worse_5pct"] <= AUTO_WORSE_SHARE)}
        if cat == "Obs_OOD":
            v["cut_required"] = AUTO_OOD_CUT
            v["cut_pass"] = bool(red >= AUTO_OOD_CUT)
        elif cat in IN_DISTRIBUTION:
            warm = g["vs_cold"].get("warm", {}).get("qp_iterations", {}).get("reduction_of_mean", math.nan)
            v["cut_required"] = warm - AUTO_IN_DISTRIBUTION_SLACK
            v["cut_pass"] = bool(red >= warm - AUTO_IN_DISTRIBUTION_SLACK)
        v["pass"] = bool(v["never_worse_pass"] and v.get("cut_pass", True))
        out[key] = v
    return out


# ----------------------------------------------------------------------------- report

def _fmt(v: float, digits: int = 0) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.{digits}f}" if digits else f"{v:.0f}"


def markdown(summary: dict[str, Any], config: EvalConfig, meta: dict[str, Any]) -> str:
    """Table I (ours) plus reductions, distributions and the bar, as Markdown."""
    g = summary["groups"]
    lines = [(f"### Table I at N = {config.num_knots} (seed {config.seed}, {config.per_category} problems per "
             f"category and environment)"), "",
             (f"Model `{meta.get('model', 'default')}` (weights sha256 {meta.get('weights_sha256', '?')[:12]}), "
             f"solver settings {json.dumps(config.solver) if config.solver else 'default GustoConfig'}; "
             "cost and iterations are means (medians in brackets); cost over instances both cold and the method "
             "solved. Run time is wall time per plan on a shared 2-core machine (indicative)."), "",
             ("| group | method | solved | cost | SCP iterations | QP iterations | Newton steps | run time (s) | "
              "first-SCP QP share |"),
             "|---|---|---|---|---|---|---|---|---|"]
    for key, d in g.items():
        for method, m in d["methods"].items():
            lines.append(f"| {key} | {method} | {m['solved']}/{m['runs']} | {m['cost']['mean']:.4g} "
                         f"({m['cost']['median']:.4g}) | {m['scp_iterations']['mean']:.2f} "
                         f"({_fmt(m['scp_iterations']['median'])}) | {_fmt(m['qp_iterations']['mean'])} "
                         f"({_fmt(m['qp_iterations']['median'])}) | {_fmt(m['newton_steps']['mean'], 1)} | "
                         f"{m['solve_time_s']['mean']:.3f} "
                         f"({m['solve_time_s']['median']:.3f}) | {m['first_scp_iteration_qp_share']:.0%} |")
    lines += ["", ("**Reduction vs cold (QP iterations)**, over the instances the baseline solved (the column 'all' "
              "includes the ones it failed): reduction of the mean with paired-bootstrap 95 % CI; "
              "per-instance reduction mean [95 % CI], median, 10th-90th percentile; share of instances where the "
              "method needs more QP iterations than cold [Wilson 95 % CI]; change of mean cost [95 % CI]."), "",
              ("| group | method | reduction of mean | all | per-instance mean | median | p10..p90 | warm worse | "
               "cost change |"), "|---|---|---|---|---|---|---|---|---|"]
    for key, d in g.items():
        pairs = list(d["vs_cold"].items())
        pairs += [(f"{m} vs cold_flight", c) for m, c in d.get("vs_cold_flight", {}).items()]
        for method, c in pairs:
            q = c.get("qp_iterations")
            if not q:
                continue
            p = q["per_instance_reduction"]
            cc = c.get("cost_change", {})
            cost = (f"{cc['change_of_mean']:+.2%} [{cc['change_of_mean_ci95'][0]:+.2%}, {cc['change_of_mean_ci95'][1]:+.2%}]"
                    if cc else "-")
            every = c.get("reduction_of_mean_all_instances", math.nan)
            lines.append(f"| {key} | {method} | {q['reduction_of_mean']:.1%} [{q['reduction_of_mean_ci95'][0]:.1%}, "
                         f"{q['reduction_of_mean_ci95'][1]:.1%}] | {every:.1%} | {p['mean']:.1%} [{p['mean_ci95'][0]:.1%}, "
                         f"{p['mean_ci95'][1]:.1%}] | {p['median']:.1%} | {p['p10']:.0%}..{p['p90']:.0%} | "
                         f"{q['share_worse']:.1%} [{q['share_worse_ci95'][0]:.1%}, {q['share_worse_ci95'][1]:.1%}] | "
                         f"{cost} |")
    if summary["bar"]:
        lines += ["", ("**Bar (issue 3)**: QP-iteration reduction of the mean >= 60 % on Trans+RotOnly and >= 50 % on "
                  "Obs_Seen with mean cost within 1 %; TransOnly no more than 5 % worse. Verdict against cold with "
                  "the same solver (dual warm start included), over the instances cold solved; the reduction "
                  "against the flight's cold start (zero duals) beside it."), "",
                  "| group | warm QP reduction vs cold | required | cost change | verdict | vs flight cold |",
                  "|---|---|---|---|---|---|"]
        for key, b in summary["bar"].items():
            flight = b.get("vs_cold_flight", math.nan)
            flight_text = f"{flight:.1%}" if math.isfinite(flight) else "-"
            lines.append(f"| {key} | {b['qp_reduction']:.1%} | >= {b['required']:.0%} | {b['cost_change']:+.2%} | "
                         f"{'pass' if b['pass'] else 'FAIL'} | {flight_text} |")
    lines += _auto_section(summary)
    violations = summary.get("oracle_check") or []
    lines += ["", ("**Oracle check**: the oracle (each problem's own converged solution as the guess) must need the "
              "fewest QP iterations of every group; " + ("it does in every group." if not violations else
              "EVALUATION ERROR, these rows beat it: " + "; ".join(
                  f"{v['group']} {v['method']} {v['mean_qp_iterations']:.1f} < {v['oracle_mean_qp_iterations']:.1f}"
                  for v in violations) + "."))]
    lines += ["", "Paper (flight, N = 800, Table I, cold -> warm): " + "; ".join(
        f"{cat} QP {v['qp_iterations'][0]} -> {v['qp_iterations'][1]}, cost {v['cost'][0]} -> {v['cost'][1]}"
        for cat, v in PAPER_TABLE_I.items()) + "."]
    times = [d["guess_time_ms"] for d in g.values() if not d.get("pooled")]
    if times:
        lines.append(f"Warm-start construction (features + MLP + replay, one thread, inside the evaluation workers): "
                     f"mean {np.mean([t['mean'] for t in times]):.2f} ms, max {max(t['max'] for t in times):.2f} ms.")
    return "\n".join(lines) + "\n"


def _pct(v: float | None) -> str:
    return f"{v:.1%}" if v is not None and math.isfinite(v) else "-"


def _cut(g: dict[str, Any], method: str) -> str:
    q = g["vs_cold"].get(method, {}).get("qp_iterations")
    if not q:
        return "-"
    lo, hi = q["reduction_of_mean_ci95"]
    return f"{_pct(q['reduction_of_mean'])} [{_pct(lo)}, {_pct(hi)}]"


def _auto_section(summary: dict[str, Any]) -> list[str]:
    """Issue 6's table: auto (and nn_set) against cold, next to the network and the paper's Obs_OOD row."""
    verdicts = summary.get("auto_bar") or {}
    if not verdicts:
        return []
    paper = PAPER_TABLE_I["Obs_OOD"]["qp_iterations"]
    lines = ["", ("**Warm starts that never hurt (issue 6)**: QP-iteration reduction of the mean vs cold [paired-bootstrap "
             "95 % CI] for `auto`, the network (`warm`) and the obstacle-set model (`nn_set`); share of instances where "
             "auto needs more than 5 % more QP iterations than cold [Wilson 95 % CI]; required: at most 5 % of any "
             f"set, Obs_OOD cut >= {AUTO_OOD_CUT:.0%} (the paper's flight warm start was {paper[1] / paper[0] - 1:.0%} "
             f"worse than cold there: {paper[0]} -> {paper[1]}), in distribution within 5 points of `warm`."), "",
             "| group | auto | warm (nn) | nn_set | auto > 5 % worse | cut required | auto cost change | auto picks | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key, v in verdicts.items():
        g = summary["groups"][key]
        lo, hi = v["share_worse_5pct_ci95"]
        cost = g["vs_cold"]["auto"].get("cost_change", {}).get("change_of_mean", math.nan)
        picks = ", ".join(f"{k} {n}" for k, n in g["methods"]["auto"].get("picks", {}).items())
        need = f">= {v['cut_required']:.1%}" if "cut_required" in v else "-"
        lines.append(f"| {key} | {_cut(g, 'auto')} | {_cut(g, 'warm')} | {_cut(g, 'nn_set')} | "
                     f"{_pct(v['share_worse_5pct'])} [{_pct(lo)}, {_pct(hi)}] | {need} | "
                     f"{cost:+.2%} | {picks} | {'pass' if v['pass'] else 'FAIL'} |")
    return lines


# ----------------------------------------------------------------------------- driver

def _atomic_text(path: Path, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def _model_meta(config: EvalConfig) -> dict[str, Any]:
    from planner_scp.learning.runtime.warm_start import default_model_path

    prefix = Path(config.model) if config.model else default_model_path()
    prefix = prefix.with_suffix("") if prefix.suffix in (".pt", ".json") else prefix
    pt = prefix.with_suffix(".pt")
    return {"model": str(config.model or "default"), "weights_sha256": hashlib.sha256(pt.read_bytes()).hexdigest()}


def code_fingerprint() -> str:
    """sha256 over the planner_scp package's Python sources: what solved an evaluation's rows.

    A resumed evaluation reuses the rows on disk; after a change to the solver (committed or not)
    they would silently mix with rows of the new code, so the fingerprint is stored and checked.
    """
    root = PACKAGE_DIR
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _solver_dirty() -> bool | None:
    """Whether the solver core has uncommitted changes (its owner tunes it while we measure)."""
    import subprocess

    core = [f"planner_scp/{room}" for room in ("core", "scp", "guesses")]
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--", *core], check=False, capture_output=True, text=True,
                             cwd=PACKAGE_DIR.parent, timeout=5)
        return bool(out.stdout.strip()) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def _write_csv(path: Path, rows: list[dict]) -> None:
    cols = ["environment", "category", "index", "horizon_s", "guess_time_s"]
    fields_ = ["status", "cost", "scp_iterations", "qp_iterations", "newton_steps", "first_qp_iterations",
               "solve_time_s", "guess"]
    header = cols + [f"{m}_{f}" for m in METHODS for f in fields_]
    with atomic_open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            out = [r[c] for c in cols]
            for m in METHODS:
                run = r.get(m) or {}
                out += [run.get(f, "") for f in fields_]
            w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in out])


def load_rows(directory: str | Path) -> list[dict]:
    rows: list[dict] = []
    for path in sorted((Path(directory) / "rows").glob("*.json")):
        rows.extend(json.loads(path.read_text()))
    return sorted(rows, key=lambda r: (r["environment"], r["category"], r["index"]))


def evaluate(directory: str | Path, config: EvalConfig | None = None, jobs: int = -1, scheduler: str | None = None,
             progress: bool = True, report_only: bool = False) -> EvalReport:
    """Run (or resume) the evaluation into ``directory``; returns the summary and its Markdown table.

    ``report_only``: solve nothing, rebuild the summary from the rows already on disk (e.g. of a
    long N = 800 run stopped early; the table then states how many instances each group has, or
    after a change to the statistics); ``config.json`` keeps the commit and code fingerprint that
    solved the rows.
    """
    config = config or EvalConfig()
    directory = Path(directory)
    (directory / "rows").mkdir(parents=True, exist_ok=True)
    meta = _model_meta(config)
    from planner_scp.learning.offline.dataset import _git_commit
    from planner_scp.scp.config import GustoConfig

    settings = {"config": asdict(config), **meta, "git_commit": _git_commit(), "solver_dirty": _solver_dirty(),
                "code_sha256": code_fingerprint(),
                "solver_config": GustoConfig().with_overrides(config.solver).to_dict()}
    cfg_path = directory / "config.json"
    if cfg_path.exists() and any((directory / "rows").glob("*.json")):
        old = json.loads(cfg_path.read_text())
        keep = ("seed", "num_knots", "solver", "model", "shard_size")
        if any(old["config"].get(k) != settings["config"].get(k) for k in keep) or old["weights_sha256"] != meta["weights_sha256"]:
            raise ProblemError("output", f"{directory} holds an evaluation with other settings or another model; "
                               "use a new directory")
        if report_only:  # nothing is solved: the rows keep the provenance of the code that solved them
            settings.update({k: old.get(k) for k in ("git_commit", "solver_dirty", "code_sha256")},
                            report_code_sha256=settings["code_sha256"])
        elif old.get("code_sha256") != settings["code_sha256"]:
            raise ProblemError("output", f"{directory} holds rows solved by other planner_scp code (code_sha256 "
                               f"{old.get('code_sha256')} != {settings['code_sha256']}): resuming would mix the two; "
                               f"delete {directory / 'rows'} or use a new directory")
    _atomic_text(cfg_path, json.dumps(settings, indent=1, sort_keys=True))
    # index-major order: a run stopped early (or --report-only on a partial run) stays balanced across groups
    tasks = [EvalTask(env, cat, s, min(s + config.shard_size, config.per_category))
             for s in range(0, config.per_category, config.shard_size)
             for cat in config.categories for env in config.environments
             if cat not in HARD_CATEGORIES or env == HARD_ENVIRONMENT]
    if not tasks:
        raise ProblemError("category", f"nothing to evaluate: the harder sets {', '.join(HARD_CATEGORIES)} exist in "
                           f"the {HARD_ENVIRONMENT} environment only")
    todo = [] if report_only else [t for t in tasks if not (directory / "rows" / t.filename).exists()]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(t.stop - t.start for t in todo), unit="problem", desc=f"evaluate N={config.num_knots}",
                   dynamic_ncols=True, smoothing=0.05)
    runner = map_unordered(evaluate_shard, todo, (config,), jobs=jobs, scheduler=scheduler)
    try:
        for task, rows in runner:
            _atomic_text(directory / "rows" / task.filename, json.dumps(rows))
            if bar is not None:
                bar.update(task.stop - task.start)
    finally:
        runner.close()
        if bar is not None:
            bar.close()
    wanted = {(t.environment, t.category) for t in tasks}
    rows = [r for r in load_rows(directory) if (r["environment"], r["category"]) in wanted
            and r["index"] < config.per_category]
    if not rows:
        raise FileNotFoundError(f"no evaluation rows in {directory / 'rows'}")
    summary = summarise(rows, config)
    import planner_scp

    results = {"settings": settings, "package_version": planner_scp.__version__, **summary}
    _atomic_text(directory / "results.json", json.dumps(json_safe(results), indent=1))
    _write_csv(directory / "instances.csv", rows)
    text = markdown(summary, config, meta)
    _atomic_text(directory / "table.md", text)
    return EvalReport(directory, summary, text)


