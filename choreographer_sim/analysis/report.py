"""``planner-scp analyze``: bags -> Table I (Markdown, CSV), figures, tracking summary, HTML report."""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np

from choreographer_sim.analysis import figures
from choreographer_sim.analysis.flightlog import FlightLog, PathArrays, read_bags
from choreographer_sim.analysis.tables import CATEGORIES, mean_ci, pairs, table_one, write_table


def _slice(arr: PathArrays, t0: float, t1: float) -> PathArrays:
    """The samples recorded between bag times t0 and t1, timed by their (simulation) header stamps."""
    m = (arr.t >= t0) & (arr.t <= t1)
    t = arr.stamp[m] if arr.stamp is not None else arr.t[m]
    return PathArrays(t, arr.position[m], arr.orientation[m])


def _first_departure(arr: PathArrays, fraction: float = 0.02) -> float | None:
    """Time at which a path first leaves its start by ``fraction`` of its largest excursion."""
    if arr.position.shape[0] < 2:
        return None
    d = np.linalg.norm(arr.position - arr.position[0], axis=1)
    if d.max() < 1e-6:
        return None
    return float(arr.t[np.argmax(d > fraction * d.max())])


def align_flown(flown: PathArrays, planned: PathArrays) -> PathArrays:
    """The flown path on the plan's clock: the robot hovers while the plan is computed, so both are
    aligned at the moment each first departs from the start."""
    tf, tp = _first_departure(flown), _first_departure(planned)
    if tf is None or tp is None:
        return flown
    shift = tf - tp
    keep = flown.t >= shift + planned.t[0] - 1.0
    return PathArrays(flown.t[keep] - shift, flown.position[keep], flown.orientation[keep])


def tracking(log: FlightLog) -> list[dict]:
    """Per flown leg: position/attitude error of the flown (truth) path against the planned segment."""
    rows = []
    by_goal = {}
    for p in log.labelled_plans():
        by_goal.setdefault((p.bag, p.trajectory, p.mode, p.leg), p)
    for leg in log.legs:
        truth = log.truth.get(leg.bag)
        plan = by_goal.get((leg.bag, leg.trajectory, leg.mode, leg.leg))
        seg = log.results.get(f"{leg.bag}|{plan.goal_id}") if plan else None
        row = {"trajectory": leg.trajectory, "category": leg.category, "mode": leg.mode, "leg": leg.leg,
               "motion_response": leg.motion_response, "aborted": leg.aborted, "reason": leg.reason,
               "position_error_max_m": math.nan, "position_error_rms_m": math.nan, "attitude_error_max_rad": math.nan}
        if truth is not None and seg is not None and seg.position.shape[0] and math.isfinite(leg.end_s):
            flown = _slice(truth, leg.start_s, leg.end_s)
            if flown.position.shape[0]:
                d = np.linalg.norm(flown.position[:, None, :] - seg.position[None, :, :], axis=2)
                nearest = np.argmin(d, axis=1)
                err = d[np.arange(len(nearest)), nearest]
                dots = np.abs(np.sum(flown.orientation * seg.orientation[nearest], axis=1))
                row.update(position_error_max_m=float(err.max()), position_error_rms_m=float(np.sqrt(np.mean(err**2))),
                           attitude_error_max_rad=float(np.max(2 * np.arccos(np.clip(dots, 0, 1)))))
        rows.append(row)
    return rows


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(path.name)}" style="max-width:100%">'


def analyze(bags: list[str | Path], out_dir: str | Path) -> dict:
    """Write the report for ``bags`` into ``out_dir``; returns the summary (also written as summary.json)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = read_bags(list(bags))
    cells = table_one(log)
    md, _ = write_table(cells, out)
    paired = pairs(log)
    fig_it = figures.iterations_figure(cells, out / "iterations.png")
    fig_pair = figures.paired_figure(paired, out / "paired.png")
    traj_dir = out / "trajectories"
    traj_dir.mkdir(exist_ok=True)
    traj_figs = []
    keyed: dict[tuple[str, int], dict[str, object]] = {}
    for p in log.labelled_plans():
        keyed.setdefault((p.trajectory, p.leg), {})[p.mode] = p
    for (traj, leg), modes in sorted(keyed.items()):
        curves: dict[str, PathArrays] = {}
        for mode in ("cold", "warm"):
            rec = modes.get(mode)
            if rec is not None:
                g = log.guesses.get(f"{rec.bag}|{rec.goal_id}")
                if g is not None:
                    curves[f"{mode} guess"] = g
        best = modes.get("warm") or modes.get("cold")
        if best is not None:
            seg = log.results.get(f"{best.bag}|{best.goal_id}")
            if seg is not None:
                curves["optimal"] = seg
            flown_leg = next((lg for lg in log.legs if (lg.bag, lg.trajectory, lg.mode, lg.leg) ==
                              (best.bag, traj, best.mode, leg)), None)
            truth = log.truth.get(best.bag)
            if flown_leg is not None and truth is not None and math.isfinite(flown_leg.end_s):
                flown = _slice(truth, flown_leg.start_s, flown_leg.end_s)
                curves["flown"] = align_flown(flown, curves["optimal"]) if "optimal" in curves else flown
        if curves:
            safe = f"{traj}_leg{leg}".replace("/", "_").replace(" ", "_")
            traj_figs.append(figures.trajectory_figure(f"{traj} leg {leg}", curves, traj_dir / f"{safe}.png"))
    track = tracking(log)
    (out / "tracking.json").write_text(json.dumps(track, indent=1))
    aborts = [t for t in track if t["aborted"]]
    summary = {
        "bags": log.bags,
        "plans": len(log.plans),
        "labelled_plans": len(log.labelled_plans()),
        "legs": len(log.legs),
        "aborted_legs": len(aborts),
        "table1": {f"{c}|{m}": vars(cell) for (c, m), cell in cells.items()},
        "paired_reduction": {},
        "topic_counts": log.topic_counts,
    }
    for cat in CATEGORIES:
        rows = paired.get(cat, [])
        if rows:
            red = [(c - w) / c for c, w, _ in rows if c > 0]
            m, h = mean_ci(red)
            summary["paired_reduction"][cat] = {"n": len(rows), "mean_reduction": m, "ci95": h,
                                                "share_warm_worse": float(np.mean([w > c for c, w, _ in rows]))}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    _write_html(out, md.read_text(), fig_it, fig_pair, traj_figs, track, summary)
    return summary


def _write_html(out: Path, table_md: str, fig_it: Path, fig_pair: Path, traj_figs: list[Path], track: list[dict],
                summary: dict) -> Path:
    def md_table(text: str) -> str:
        rows = [r.strip().strip("|").split("|") for r in text.strip().splitlines() if not set(r) <= set("|-")]
        body = "".join("<tr>" + "".join(f"<{'th' if i == 0 else 'td'}>{html.escape(c.strip())}</{'th' if i == 0 else 'td'}>"
                                        for c in r) + "</tr>" for i, r in enumerate(rows))
        return f"<table border=1 cellspacing=0 cellpadding=3>{body}</table>"

    track_rows = "".join(
        f"<tr><td>{html.escape(str(t['trajectory']))}</td><td>{t['category']}</td><td>{t['mode']}</td><td>{t['leg']}</td>"
        f"<td>{t['motion_response']}</td><td>{'ABORTED: ' + html.escape(t['reason']) if t['aborted'] else ''}</td>"
        f"<td>{t['position_error_max_m']:.3f}</td><td>{t['attitude_error_max_rad']:.3f}</td></tr>" for t in track)
    red = "".join(f"<li>{c}: mean QP-iteration reduction {v['mean_reduction']:.1%} +- {v['ci95']:.1%} (n={v['n']}), "
                  f"warm worse in {v['share_warm_worse']:.0%}</li>" for c, v in summary["paired_reduction"].items())
    doc = f"""<!doctype html><html><head><meta charset="utf-8"><title>planner_scp post-flight report</title></head>
<body style="font-family:sans-serif;max-width:1100px;margin:auto">
<h1>Post-flight report</h1><p>Bags: {html.escape(', '.join(summary['bags']))}; {summary['labelled_plans']} labelled plans,
{summary['legs']} legs, {summary['aborted_legs']} aborted.</p>
<h2>Table I: cold vs warm</h2>{md_table(table_md)}<ul>{red}</ul>
<h2>Iterations</h2>{_img(fig_it)}<h2>Paired instances</h2>{_img(fig_pair)}
<h2>Tracking and aborts</h2><table border=1 cellspacing=0 cellpadding=3><tr><th>trajectory</th><th>category</th>
<th>mode</th><th>leg</th><th>motion response</th><th>abort</th><th>max position error [m]</th>
<th>max attitude error [rad]</th></tr>{track_rows}</table>
<h2>Trajectories</h2>{''.join(f'<h3>{html.escape(p.stem)}</h3>' + _img(p) for p in traj_figs)}
</body></html>"""
    path = out / "report.html"
    path.write_text(doc)
    return path
