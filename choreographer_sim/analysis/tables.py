"""Table I and the paired statistics, computed from :class:`FlightLog` plan records."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from choreographer_sim.analysis.flightlog import FlightLog, PlanRecord
from choreographer_sim.mission_file import CATEGORIES, MODES

SUCCESS = 1
#: the paper's flight Table I (cold, warm): cost, QP iterations, run time (s)
PAPER_TABLE_I = {"TransOnly": ((0.6311, 2096, 8.3), (0.6326, 2357, 8.9)),
                 "Trans+RotOnly": ((0.0025, 634, 2.6), (0.0024, 254, 1.1)),
                 "Obs_Seen": ((0.5700, 4182, 14.3), (0.3902, 2106, 7.0)),
                 "Obs_OOD": ((0.5844, 2855, 11.2), (0.6529, 3065, 12.7))}


@dataclass(frozen=True)
class Cell:
    n: int
    cost: float
    qp_iterations: float
    qp_iterations_std: float
    scp_iterations: float
    solve_time_s: float
    max_solve_time_s: float = math.nan
    qp_iterations_median: float = math.nan  # the mean rests on a few QPs the Newton start gave up on
    newton_steps: float = math.nan  # mean dual active-set steps (where the bag's statuses carry them)


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else math.nan


def successful(log: FlightLog) -> list[PlanRecord]:
    """Labelled planner_scp plans that succeeded (the ones Table I averages)."""
    return [p for p in log.labelled_plans() if p.response == SUCCESS and p.mode in MODES]


def table_one(log: FlightLog) -> dict[tuple[str, str], Cell]:
    out = {}
    plans = successful(log)
    for cat in CATEGORIES:
        for mode in MODES:
            sel = [p for p in plans if p.category == cat and p.mode == mode]
            qp = [p.get("qp_iterations") for p in sel]
            times = [p.get("solve_time_s") for p in sel]
            newton = [p.get("newton_steps") for p in sel]
            out[(cat, mode)] = Cell(len(sel), _mean([p.get("cost") for p in sel]), _mean(qp),
                                    float(np.std(qp)) if qp else math.nan, _mean([p.get("scp_iterations") for p in sel]),
                                    _mean(times), float(max(times)) if times else math.nan,
                                    float(np.median(qp)) if qp else math.nan, _mean(newton))
    return out


def pairs(log: FlightLog, key: str = "qp_iterations", mode: str = "warm") -> dict[str, list[tuple[float, float, str]]]:
    """Per category, (cold, ``mode``, instance) for every trajectory leg flown successfully both ways."""
    by: dict[tuple[str, str, int], dict[str, PlanRecord]] = {}
    for p in successful(log):
        by.setdefault((p.category, p.trajectory, p.leg), {})[p.mode] = p
    out: dict[str, list[tuple[float, float, str]]] = {c: [] for c in CATEGORIES}
    for (cat, traj, leg), modes in sorted(by.items()):
        if "cold" in modes and mode in modes:
            out.setdefault(cat, []).append((modes["cold"].get(key), modes[mode].get(key), f"{traj}/{leg}"))
    return out


def mean_ci(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """Mean and the half-width of its confidence interval from the standard error (t distribution)."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 0:
        return math.nan, math.nan
    if arr.size == 1:
        return float(arr[0]), math.nan
    sem = float(np.std(arr, ddof=1) / np.sqrt(arr.size))
    return float(arr.mean()), float(stats.t.ppf(0.5 + level / 2, arr.size - 1) * sem)


def _fmt(v: float, digits: int = 4) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}g}"


def table_markdown(cells: dict[tuple[str, str], Cell]) -> str:
    """Table I as the paper lays it out (cost, then QP iterations with run time, per category), one row
    per mode the bag holds, the paper's flight rows below."""
    head = ("| Method | " + " | ".join(f"cost {c}" for c in CATEGORIES) + " | "
            + " | ".join(f"QP iterations (run time s) {c}" for c in CATEGORIES) + " |")
    lines = [head, "|" + "---|" * (1 + 2 * len(CATEGORIES))]
    for mode in MODES:
        if not any(cells[(c, mode)].n for c in CATEGORIES):
            continue
        costs = [_fmt(cells[(c, mode)].cost) for c in CATEGORIES]
        its = [f"{_fmt(cells[(c, mode)].qp_iterations, 5)} ({_fmt(cells[(c, mode)].solve_time_s, 3)} s, "
               f"n={cells[(c, mode)].n})" for c in CATEGORIES]
        lines.append(f"| SCP {mode} | " + " | ".join(costs) + " | " + " | ".join(its) + " |")
    for i, label in enumerate(("paper (flight) cold", "paper (flight) warm")):
        costs = [_fmt(PAPER_TABLE_I[c][i][0]) for c in CATEGORIES]
        its = [f"{PAPER_TABLE_I[c][i][1]} ({PAPER_TABLE_I[c][i][2]} s)" for c in CATEGORIES]
        lines.append(f"| {label} | " + " | ".join(costs) + " | " + " | ".join(its) + " |")
    longest = max((c.max_solve_time_s for c in cells.values() if math.isfinite(c.max_solve_time_s)), default=math.nan)
    lines += ["", f"Longest successful plan: {_fmt(longest, 3)} s (plan time is the planner's solve_time_s).", "",
              ("Where the work is: mean SCP iterations / median QP iterations / mean Newton steps (a QP the "
               "Newton start solves costs one ADMM iteration, so a few QPs it gave up on make the means above)."), "",
              "| Method | " + " | ".join(CATEGORIES) + " |", "|" + "---|" * (1 + len(CATEGORIES))]
    for mode in MODES:
        if any(cells[(c, mode)].n for c in CATEGORIES):
            work = [f"{_fmt(cells[(c, mode)].scp_iterations, 3)} / {_fmt(cells[(c, mode)].qp_iterations_median, 4)} / "
                    f"{_fmt(cells[(c, mode)].newton_steps, 3)}" for c in CATEGORIES]
            lines.append(f"| SCP {mode} | " + " | ".join(work) + " |")
    return "\n".join(lines) + "\n"


def write_table(cells: dict[tuple[str, str], Cell], out_dir: Path) -> tuple[Path, Path]:
    md = out_dir / "table1.md"
    md.write_text(table_markdown(cells))
    path = out_dir / "table1.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["category", "mode", "n", "mean_cost", "mean_qp_iterations", "std_qp_iterations",
                    "mean_scp_iterations", "mean_solve_time_s", "max_solve_time_s", "median_qp_iterations",
                    "mean_newton_steps"])
        for (cat, mode), c in cells.items():
            w.writerow([cat, mode, c.n, c.cost, c.qp_iterations, c.qp_iterations_std, c.scp_iterations, c.solve_time_s,
                        c.max_solve_time_s, c.qp_iterations_median, c.newton_steps])
    return md, path
