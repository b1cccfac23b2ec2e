"""``planner-scp analyze``: bags -> Table I (Markdown, CSV), figures, tracking summary, HTML report."""

from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreographer_sim.analysis import figures
from choreographer_sim.analysis.flightlog import FlightLog, LegRecord, MotionRecord, PathArrays, read_bags
from choreographer_sim.analysis.tables import CATEGORIES, mean_ci, pairs, table_one, write_table
from choreographer_sim.bag import lost_messages


@dataclass
class LegFlight:
    """One leg's flight in one time base (sim-time header stamps): the flown path and the reference the
    controller tracked at the same instants; ``t`` is seconds from the start of the control segment."""

    t: np.ndarray
    flown: PathArrays
    reference_position: np.ndarray
    reference_orientation: np.ndarray
    source: str
    window: tuple[float, float]  # sim-time stamps, s


def leg_motion(log: FlightLog, leg: LegRecord) -> MotionRecord | None:
    """The motion result of a leg: by the goal id its leg_end event names, else the last one received
    (log time) inside the leg's mission events."""
    gid = leg.values.get("motion_goal_id")
    if gid:
        return log.motions.get(f"{leg.bag}|{gid}")
    inside = [m for m in log.motions.values()
              if m.bag == leg.bag and leg.start_s <= m.time_s <= (leg.end_s if math.isfinite(leg.end_s) else math.inf)]
    return inside[-1] if inside else None


def leg_flight(log: FlightLog, leg: LegRecord) -> LegFlight | None:
    """The flown path of a leg and its reference, from the leg's own control window (None: nothing flown)."""
    motion = leg_motion(log, leg)
    flown = log.flown.get(leg.bag)
    if motion is None or flown is None:
        return None
    t0, t1 = motion.control_window
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
        return None
    segments = [(s, seg) for s, seg in log.control_segments.get(leg.bag, []) if t0 - 1e-6 <= s <= t1]
    if not segments:  # no controller segment in the bag: the plan's, started at the control start
        seg = log.result_segments.get(f"{leg.bag}|{motion.values.get('plan_goal_id', '')}")
        if seg is None:
            return None
        segments = [(t0, seg)]
    m = (flown.t >= t0 - 1e-9) & (flown.t <= t1 + 1e-9)
    if not np.any(m):
        return None
    stamps = flown.t[m]
    ref_p = np.zeros((stamps.size, 3))
    ref_q = np.zeros((stamps.size, 4))
    starts = np.array([s for s, _ in segments])
    active = np.clip(np.searchsorted(starts, stamps, side="right") - 1, 0, len(segments) - 1)
    for i, (start, seg) in enumerate(segments):
        sel = active == i
        if np.any(sel):
            ref_p[sel], ref_q[sel], _, _ = seg.sample_many(stamps[sel] - start)
    t = stamps - t0
    return LegFlight(t, PathArrays(t, flown.position[m], flown.orientation[m], stamps), ref_p, ref_q,
                     log.flown_source.get(leg.bag, ""), (t0, t1))


def tracking(log: FlightLog) -> list[dict]:
    """Per leg: the flown path against the reference at the same instants (sim time), over the leg's flight."""
    rows = []
    for leg in log.legs:
        row = {"trajectory": leg.trajectory, "category": leg.category, "mode": leg.mode, "leg": leg.leg,
               "motion_response": leg.motion_response, "aborted": leg.aborted, "reason": leg.reason,
               "position_error_max_m": math.nan, "position_error_rms_m": math.nan, "attitude_error_max_rad": math.nan,
               "samples": 0, "flown_source": "", "flight_s": math.nan}
        flight = leg_flight(log, leg)
        if flight is not None:
            err = np.linalg.norm(flight.flown.position - flight.reference_position, axis=1)
            dots = np.abs(np.sum(flight.flown.orientation * flight.reference_orientation, axis=1))
            row.update(position_error_max_m=float(err.max()), position_error_rms_m=float(np.sqrt(np.mean(err ** 2))),
                       attitude_error_max_rad=float(np.max(2 * np.arccos(np.clip(dots, 0, 1)))),
                       samples=int(err.size), flown_source=flight.source,
                       flight_s=float(flight.window[1] - flight.window[0]))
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
        for mode in ("cold", "warm", "auto"):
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
            flight = leg_flight(log, flown_leg) if flown_leg is not None else None
            if flight is not None:
                curves["flown"] = flight.flown  # on the segment's clock: t = 0 when the controller started it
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
        # per bag and topic, messages published but never recorded (gaps in the publication sequence numbers)
        "lost_messages": {bag: lost_messages(bag) for bag in log.bags},
        "flown_source": log.flown_source,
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


def _lost_line(lost: dict[str, dict[str, int]]) -> str:
    """The report's line on messages the recorder lost (one-writer topics, from their sequence numbers)."""
    total: dict[str, int] = {}
    for per_bag in lost.values():
        for topic, n in per_bag.items():
            if n:
                total[topic] = total.get(topic, 0) + n
    if not total:
        return "The recorder lost no message of a one-writer topic."
    return html.escape("Messages lost before the recorder: " + ", ".join(f"{t} {n}" for t, n in sorted(total.items())))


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
{summary['legs']} legs, {summary['aborted_legs']} aborted. {_lost_line(summary['lost_messages'])}</p>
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
