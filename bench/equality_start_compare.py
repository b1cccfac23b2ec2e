"""Compare two `planner-scp evaluate` runs of the same test set, the second with ``equality_start``.

Pairs the instances of ``BASE`` and ``EQUALITY`` (same seed, N and problems; the first run without
the equality start, the second with it, as their ``results.json`` record) and writes, per set and method (cold, warm, auto): mean QP
iterations and plan time in both runs, the change, the share of instances the equality start made
more than 5 % worse, the solved counts, the largest relative cost change, and auto's cut versus cold
in each run. Means are over the instances every compared method solved in both runs.

    .venv/bin/python bench/equality_start_compare.py bench/learning/n40-auto bench/learning/n40-eqstart \
        -o bench/results/equality_start_n40.json
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

METHODS = ("cold", "warm", "auto")


def _rows(directory: Path) -> dict[tuple[str, str, str], dict]:
    with open(directory / "instances.csv", newline="") as fh:
        return {(r["environment"], r["category"], r["index"]): r for r in csv.DictReader(fh)}


def compare(base: dict, eq: dict) -> list[dict]:
    out = []
    for group in sorted({k[:2] for k in base}):
        keys = [k for k in base if k[:2] == group and k in eq]
        both = [k for k in keys if all(d[k][f"{m}_status"] == "solved" for d in (base, eq) for m in METHODS)]
        rec = {"group": "/".join(group), "n": len(keys), "paired": len(both)}
        for m in METHODS:
            qb = np.array([float(base[k][f"{m}_qp_iterations"]) for k in both])
            qe = np.array([float(eq[k][f"{m}_qp_iterations"]) for k in both])
            tb = np.array([float(base[k][f"{m}_solve_time_s"]) for k in both])
            te = np.array([float(eq[k][f"{m}_solve_time_s"]) for k in both])
            cb = np.array([float(base[k][f"{m}_cost"]) for k in both])
            ce = np.array([float(eq[k][f"{m}_cost"]) for k in both])
            rec[m] = {"qp_base": float(qb.mean()), "qp_equality": float(qe.mean()), "cut": float(1 - qe.mean() / qb.mean()),
                      "time_base_s": float(tb.mean()), "time_equality_s": float(te.mean()),
                      "worse_5pct_share": float(np.mean(qe > 1.05 * qb)),
                      "solved_base": sum(base[k][f"{m}_status"] == "solved" for k in keys),
                      "solved_equality": sum(eq[k][f"{m}_status"] == "solved" for k in keys),
                      "max_rel_cost_change": float(np.max(np.abs(ce / cb - 1))) if both else 0.0}
        rec["auto_cut_vs_cold_base"] = 1 - rec["auto"]["qp_base"] / rec["cold"]["qp_base"]
        rec["auto_cut_vs_cold_equality"] = 1 - rec["auto"]["qp_equality"] / rec["cold"]["qp_equality"]
        out.append(rec)
    return out


def table(rows: list[dict]) -> str:
    header = ("| group | paired | cold QP (change, > 5 % worse) | warm QP (change) | auto QP (change, > 5 % worse) | "
              "auto plan time s | solved cold / auto | auto cut vs cold: off -> on |")
    lines = [header, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c, w, a = r["cold"], r["warm"], r["auto"]
        lines.append(f"| {r['group']} | {r['paired']} | {c['qp_base']:.0f} -> {c['qp_equality']:.0f} ({c['cut']:+.0%}, "
                     f"{c['worse_5pct_share']:.0%}) | {w['qp_base']:.0f} -> {w['qp_equality']:.0f} ({w['cut']:+.0%}) | "
                     f"{a['qp_base']:.0f} -> {a['qp_equality']:.0f} ({a['cut']:+.0%}, {a['worse_5pct_share']:.0%}) | "
                     f"{a['time_base_s']:.3g} -> {a['time_equality_s']:.3g} | {c['solved_base']}->{c['solved_equality']} / "
                     f"{a['solved_base']}->{a['solved_equality']} | {r['auto_cut_vs_cold_base']:.0%} -> "
                     f"{r['auto_cut_vs_cold_equality']:.0%} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("equality", type=Path)
    ap.add_argument("-o", "--output", type=Path, required=True)
    a = ap.parse_args()
    for directory, wanted in ((a.base, False), (a.equality, True)):
        solver = json.loads((directory / "results.json").read_text())["settings"].get("solver_config", {})
        if solver.get("equality_start", False) is not wanted:  # runs before the option have no key: off
            raise SystemExit(f"{directory} was {'not ' if wanted else ''}run with the equality start")
    rows = compare(_rows(a.base), _rows(a.equality))
    a.output.write_text(json.dumps({"base": str(a.base), "equality": str(a.equality), "rows": rows}, indent=1))
    print(table(rows))


if __name__ == "__main__":
    main()
