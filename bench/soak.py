"""Soak: many plans through the planner_scp node and many closed-loop motions, in ONE process.

One :class:`~choreographer_sim.ros.system.SimSystem` (planner_scp + trapezoidal + simulator +
choreographer on one loopback-only ROS context, no recorder) and one extra client node:

1. ``--plans`` plan requests published straight to the planner node (``mob/planner_scp/plan/goal``),
   one at a time, small N (``--num-knots``), seeded varied start/goal poses in the JEM (moves of
   0.1-0.6 m, random yaw); latency = goal published -> status received;
2. ``--motions`` closed-loop MOVEs through the choreographer (SCP planner, simulator at
   ``--rtf`` x real time), alternating between two nearby poses; latency = MOVE sent -> result.

RSS (VmRSS), thread count and open file descriptors (/proc/self) are sampled after ``gc.collect()``
at the start (system up, one warm-up plan done), after each quarter of the plans and after each
quarter of the motions. Latency percentiles (p50/p90/p99) are reported per quarter of each phase.

    nice -n 10 .venv/bin/python bench/soak.py --plans 500 --motions 100 -o bench/results/soak.json \\
        --readme bench/README.md

On the flight's grid (issue 23): N cycles through 400, 500, 600, 700, 800 for the plans and for the
motions' plans (``--num-knots-range``), no time budget on the direct plans, figures per N::

    nice -n 10 .venv/bin/python bench/soak.py --plans 100 --motions 50 --num-knots-range 400 800 \\
        --plan-budget 0 --plan-timeout 300 --motion-timeout 600 --rtf 50 \\
        -o bench/results/soak_flight_grid.json --readme bench/README.md
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "bench"))  # readme_sections, also when imported as a module (tests)
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from planner_scp.ros.env import configure_loopback, reserve_domain_id

configure_loopback(0, export_domain=False)

import numpy as np
from readme_sections import replace_section

#: Plan poses are drawn around here (inside the JEM keep-in box with margin for the robot).
CENTRE = np.array([10.9, -7.0, 4.9])
SPREAD = np.array([0.4, 1.5, 0.25])
MOTION_A = ((10.9, -7.0, 4.9), (0.0, 0.0, 0.0, 1.0))
MOTION_B = ((11.05, -6.9, 4.95), (0.0, 0.0, 0.0871557, 0.9961947))
SECTION = "## Soak and faults (issue 7)"


def process_sample() -> dict[str, float]:
    """RSS (MB), threads and open fds of this process, after a garbage collection."""
    gc.collect()
    rss_kb, threads = 0, 0
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                rss_kb = int(line.split()[1])
            elif line.startswith("Threads:"):
                threads = int(line.split()[1])
    return {"rss_mb": round(rss_kb / 1024.0, 2), "threads": threads, "fds": len(os.listdir("/proc/self/fd")),
            "python_threads": threading.active_count(), "t_s": round(time.monotonic(), 3)}


def percentiles(values: list[float]) -> dict[str, float]:
    """n, p50/p90/p99 and max of ``values`` (seconds)."""
    if not values:
        return {"n": 0}
    a = np.asarray(values, float)
    return {"n": int(a.size), "p50": round(float(np.percentile(a, 50)), 4), "p90": round(float(np.percentile(a, 90)), 4),
            "p99": round(float(np.percentile(a, 99)), 4), "max": round(float(a.max()), 4)}


def quarters(n: int) -> list[int]:
    """End indices of the four quarters of ``n`` items (some may repeat for n < 4)."""
    return [max(1, round(n * k / 4)) for k in (1, 2, 3, 4)] if n else []


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def plan_cases(n: int, seed: int) -> list[tuple[tuple, tuple]]:
    """``n`` seeded (start, goal) pose pairs: start near CENTRE, a 0.1-0.6 m move, random yaws."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        start = CENTRE + rng.uniform(-1, 1, 3) * SPREAD
        d = rng.normal(size=3)
        goal = start + d / np.linalg.norm(d) * rng.uniform(0.1, 0.6)
        goal = np.clip(goal, CENTRE - SPREAD - 0.1, CENTRE + SPREAD + 0.1)
        out.append(((tuple(start), _yaw_quat(rng.uniform(-np.pi, np.pi))),
                    (tuple(goal), _yaw_quat(rng.uniform(-np.pi, np.pi)))))
    return out


class PlanClient:
    """Publishes plan goals to the planner node and waits for each status (thread-safe)."""

    def __init__(self, runtime: Any) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus

        from planner_scp.ros import convert as rc
        from planner_scp.ros.interface import plan_topic
        from planner_scp.ros.qos import RELIABLE

        self.rc = rc
        self.cond = threading.Condition()
        self.statuses: dict[str, tuple[int, str, float, dict[str, str]]] = {}
        self.node = runtime.add(rclpy.create_node("soak_plan_client", context=runtime.context))
        from nav_msgs.msg import Path as PathMsg

        self.pub = self.node.create_publisher(PathMsg, plan_topic("scp", "goal"), RELIABLE)
        self.sub = self.node.create_subscription(DiagnosticStatus, plan_topic("scp", "status"), self._on_status, RELIABLE)
        self._ns = time.time_ns()

    def _on_status(self, msg: Any) -> None:
        v = self.rc.status_values(msg)
        with self.cond:
            self.statuses[v.get("goal_id", "")] = (int(v.get("response", "-999")), msg.message, time.monotonic(), v)
            self.cond.notify_all()

    def connected(self) -> bool:
        return self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0

    def plan(self, start: tuple, goal: tuple, timeout_s: float) -> tuple[int, str, float, dict[str, str]]:
        """(response, message, latency s, status values) of one plan; response -999 on timeout."""
        self._ns = max(self._ns + 1_000, time.time_ns())
        stamp = self.rc.ns_to_stamp(self._ns)
        gid = str(self.rc.goal_id_of(stamp))
        t0 = time.monotonic()
        self.pub.publish(self.rc.make_path([start, goal], stamp, "world"))
        with self.cond:
            while gid not in self.statuses:
                left = t0 + timeout_s - time.monotonic()
                if left <= 0:
                    return -999, "no status (timeout)", timeout_s, {}
                self.cond.wait(min(left, 0.1))
            code, message, t1, values = self.statuses.pop(gid)
        return code, message, t1 - t0, values


def knots_schedule(count: int, num_knots: int | tuple[int, int], seed: int) -> list[int]:
    """N of each of ``count`` operations: ``num_knots`` itself, or for a range (lo, hi) the five values
    lo, ..., hi evenly spaced, each equally often, in a seeded order."""
    if isinstance(num_knots, int):
        return [num_knots] * count
    grid = [int(np.rint(v)) for v in np.linspace(num_knots[0], num_knots[1], 5)]
    out = [grid[i % len(grid)] for i in range(count)]
    np.random.default_rng([seed, 23]).shuffle(out)
    return out


def run_soak(plans: int = 500, motions: int = 100, *, num_knots: int | tuple[int, int] = 20, rtf: float = 50.0,
             seed: int = 7, plan_timeout_s: float = 30.0, motion_timeout_s: float = 60.0,
             plan_budget_s: float = 10.0, log: Any = None) -> dict[str, Any]:
    """Run the soak (see the module docstring) and return the figures. ``num_knots``: one N, or a range
    (lo, hi) whose five evenly spaced values the plans and the motions cycle through (the flight grid:
    400-800); ``plan_budget_s``: the planner's ``max_time`` for the direct plans and the choreographer's
    deadline (pushed as ``max_time``) for the motions' plans (0: none for the direct plans)."""
    from choreographer_sim.codes import MotionResponse
    from choreographer_sim.ros.system import SimSystem, to_parameters

    say = log or (lambda s: None)
    samples: dict[str, dict[str, float]] = {}
    plan_lat: list[float] = []
    plan_codes: dict[str, int] = {}
    plan_fail_examples: list[str] = []
    motion_lat: list[float] = []
    motion_codes: dict[str, int] = {}
    motion_fail_examples: list[str] = []
    plan_records: list[dict[str, Any]] = []
    plan_knots = knots_schedule(plans, num_knots, seed)
    motion_knots = knots_schedule(motions, num_knots, seed + 1)
    first_n = num_knots if isinstance(num_knots, int) else num_knots[0]
    deadline = plan_budget_s if plan_budget_s > 0 else 3600.0
    t_begin = time.monotonic()
    with reserve_domain_id() as lease, SimSystem(
            domain_id=lease.domain_id, record=False, planner_params={"num_knots": first_n, "max_time": plan_budget_s},
            simulator_params={"real_time_factor": rtf, "telemetry_rate_hz": 5.0},
            choreographer_params={"timeout_plan_deadline": deadline, "timeout_plan_response": 30.0}) as system:
        client = PlanClient(system.runtime)
        system.wait_ready()
        t0 = time.monotonic()
        while not client.connected():
            if time.monotonic() - t0 > 20:
                raise TimeoutError("soak plan client did not connect to the planner")
            time.sleep(0.05)
        cases = plan_cases(plans + 1, seed)
        # warm-up: first imports, OSQP, and the per-N caches (one QP layout per N) of every N to come
        for n in sorted(set(plan_knots) | set(motion_knots)):
            system.planner.set_parameters(to_parameters({"num_knots": n}))
            client.plan(*cases[0], timeout_s=plan_timeout_s)
        samples["start"] = process_sample()
        say(f"start: {samples['start']}")
        ends = quarters(plans)
        for i, (start, goal) in enumerate(cases[1:], start=1):
            n = plan_knots[i - 1]
            if system.planner.get_parameter("num_knots").value != n:
                system.planner.set_parameters(to_parameters({"num_knots": n}))
            code, message, lat, values = client.plan(start, goal, plan_timeout_s)
            plan_lat.append(lat)
            plan_records.append({"num_knots": n, "response": code, "latency_s": round(lat, 4),
                                 **{k: values[k] for k in ("solve_time_s", "scp_iterations", "qp_iterations",
                                                           "initial_guess") if k in values}})
            plan_codes[str(code)] = plan_codes.get(str(code), 0) + 1
            if code != 1 and len(plan_fail_examples) < 5:
                plan_fail_examples.append(f"{code}: {message[:160]}")
            for q, end in enumerate(ends, start=1):
                if i == end and f"plans_q{q}" not in samples:
                    samples[f"plans_q{q}"] = process_sample()
                    say(f"plans {i}/{plans}: {samples[f'plans_q{q}']}")
        mends = quarters(motions)
        for j in range(1, motions + 1):
            target = MOTION_B if j % 2 else MOTION_A
            if not isinstance(num_knots, int):
                system.choreographer.set_parameters(to_parameters({"plan_num_knots": motion_knots[j - 1]}))
            t1 = time.monotonic()
            try:
                code, message, values = system.move([target], timeout_s=motion_timeout_s)
            except TimeoutError:
                code, message, values = -999, "no motion result (timeout)", {}
            if code != MotionResponse.SUCCESS and len(motion_fail_examples) < 5:
                motion_fail_examples.append(f"#{j} {code}: {message[:160]} (plan {values.get('plan_response_name', '')})")
            motion_lat.append(time.monotonic() - t1)
            try:
                name = MotionResponse(code).name
            except ValueError:
                name = str(code)
            motion_codes[name] = motion_codes.get(name, 0) + 1
            for q, end in enumerate(mends, start=1):
                if j == end and f"motions_q{q}" not in samples:
                    samples[f"motions_q{q}"] = process_sample()
                    say(f"motions {j}/{motions}: {samples[f'motions_q{q}']}")
        samples["end"] = process_sample()
    samples["after_close"] = process_sample()

    def by_quarter(lat: list[float]) -> list[dict[str, float]]:
        out, lo = [], 0
        for hi in quarters(len(lat)):
            out.append(percentiles(lat[lo:hi]))
            lo = hi
        return out

    q2 = samples.get("plans_q2", samples["start"])
    by_knots = {}
    for n in sorted({r["num_knots"] for r in plan_records}):
        rows = [r for r in plan_records if r["num_knots"] == n]
        by_knots[str(n)] = {"plans": len(rows), "success": sum(r["response"] == 1 for r in rows),
                            "latency_s": percentiles([r["latency_s"] for r in rows])}
    return {
        "plans": plans, "motions": motions, "num_knots": num_knots if isinstance(num_knots, int) else list(num_knots),
        "real_time_factor": rtf, "seed": seed, "plan_budget_s": plan_budget_s,
        "plan_by_num_knots": by_knots, "plan_records": plan_records,
        "plan_responses": plan_codes, "plan_failure_examples": plan_fail_examples,
        "plans_answered": sum(v for k, v in plan_codes.items() if k != "-999"),
        "motion_results": motion_codes, "motion_failure_examples": motion_fail_examples,
        "plan_latency_s_by_quarter": by_quarter(plan_lat), "plan_latency_s": percentiles(plan_lat),
        "motion_latency_s_by_quarter": by_quarter(motion_lat), "motion_latency_s": percentiles(motion_lat),
        "samples": samples,
        "rss_growth_mb_start_to_end": round(samples["end"]["rss_mb"] - samples["start"]["rss_mb"], 2),
        "rss_growth_mb_q2_to_end": round(samples["end"]["rss_mb"] - q2["rss_mb"], 2),
        "threads_start_end": [samples["start"]["threads"], samples["end"]["threads"]],
        "fds_start_end": [samples["start"]["fds"], samples["end"]["fds"]],
        "wall_s": round(time.monotonic() - t_begin, 1),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "load_average_end": [round(x, 2) for x in os.getloadavg()]},
    }


def markdown(r: dict[str, Any], command: str) -> str:
    """The README section for the figures ``r``."""
    s = r["samples"]
    lines = [SECTION, "",
             (f"One process: the planner_scp node, choreographer, trapezoidal planner and simulator (`SimSystem`, no "
             f"recorder) plus a plan client; {r['plans']} plans straight to the planner node (N = {r['num_knots']}, "
             f"seeded start/goal in the JEM, 0.1-0.6 m moves, random yaw, one at a time), then {r['motions']} "
             f"closed-loop MOVEs through the choreographer (simulator at {r['real_time_factor']:g}x real time). "
             f"RSS/threads/fds from /proc/self after gc. 2 shared CPUs, load average at the end "
             f"{r['machine']['load_average_end']}; wall time {r['wall_s']} s. Figures: `bench/results/soak.json`."),
             "", "Reproduce:", "", "```", command, "```", "",
             "| sample | RSS MB | threads | open fds |", "|---|---|---|---|"]
    for name, v in s.items():
        lines.append(f"| {name} | {v['rss_mb']:.1f} | {v['threads']} | {v['fds']} |")
    lines += ["", "| phase | quarter | n | p50 s | p90 s | p99 s | max s |", "|---|---|---|---|---|---|---|"]
    for phase, key in (("plans", "plan_latency_s_by_quarter"), ("motions", "motion_latency_s_by_quarter")):
        for q, v in enumerate(r[key], start=1):
            if v.get("n"):
                lines.append(f"| {phase} | Q{q} | {v['n']} | {v['p50']:.3f} | {v['p90']:.3f} | {v['p99']:.3f} | "
                             f"{v['max']:.3f} |")
    lines += ["",
              (f"- plans answered {r['plans_answered']}/{r['plans']}; responses {r['plan_responses']}; "
              f"motion results {r['motion_results']}"),
              (f"- RSS start -> end {r['rss_growth_mb_start_to_end']:+.1f} MB (second quarter of the plans -> end "
              f"{r['rss_growth_mb_q2_to_end']:+.1f} MB); threads {r['threads_start_end'][0]} -> "
              f"{r['threads_start_end'][1]}; fds {r['fds_start_end'][0]} -> {r['fds_start_end'][1]}"),
              ]
    if r["plan_failure_examples"]:
        lines.append(f"- plan failures (first {len(r['plan_failure_examples'])}): "
                     + "; ".join(f"`{e}`" for e in r["plan_failure_examples"]))
    lines += ["", NOTES.strip(), "", FAULTS_TEXT.strip(), ""]
    fuzz = ROOT / "bench" / "results" / "fuzz.json"
    if fuzz.is_file():
        f = json.loads(fuzz.read_text())
        lines += ["### Fuzz cases (issue 7)", "",
                  (f"{f['total_cases']} cases tried, {f['crashes']} crashes, {f['hangs']} hangs "
                  f"(`bench/results/fuzz.json`, {f['wall_s']} s):"), "",
                  (f"- node goals (fuzzing client of `test/test_fuzz_node.py`, real node): {f['node_goals']['cases']} "
                  f"-> {f['node_goals']['statuses']}; the node plans correctly afterwards: "
                  f"{f['node_goals']['plans_correctly_afterwards']}"),
                  (f"- problem mappings (hypothesis `problem_dicts`): {f['problem_dicts']} (this junk-heavy strategy "
                   "almost never draws a loadable problem; the accepted path is fuzzed by "
                   "`test_plausible_problems_validate_consistently`, not counted here)"),
                  f"- problem-file bytes: {f['file_bytes']}; solver overrides: {f['solver_overrides']}",
                  (f"- parameter updates (the validators the planner and choreographer nodes call, in-process, not over "
                   f"the SetParameters service; an accepted planner "
                   f"set must also build its settings): planner {f.get('planner_parameter_updates', {})}, "
                   f"choreographer {f.get('choreographer_parameter_updates', {})}"),
                  f"- `plan()` on sampled problems with 1-5 SCP iterations: {f['plan_calls']['statuses']}", "",
                  "Reproduce:", "", "```", f["command"], "```", ""]
    return "\n".join(lines) + "\n"


#: Reading of the 500 + 100 runs of 2026-12-13 (edit after a new run).
NOTES = """
Notes (2026-12-13, 2 runs): no memory growth (+2.7 MB over 600 operations, flat after the first quarter), no leaked
threads or descriptors (21 / 24 throughout; closing the system drops them to 6 / 9). Latency per quarter is stable in
the run above (plan p50 0.19-0.23 s, p90 0.40-0.47 s; the p99/max outliers up to 1.5 s are scattered, not trending;
other jobs shared the 2 CPUs, load ~5). The first run (before the fix below) showed plan p90 rising from 0.47 s (Q1)
to 0.74 s (Q4) under load ~6; not reproduced, so read as machine load. The first run also found a bug: 1 of 100
motions ended ALREADY_THERE instead of flying, because the choreographer judged the goal against a `loc/pose` queued
from before the previous flight (the 50x pose stream outran its executor; lag up to 0.13 m at the result, 3 of 30
back-to-back moves). Fixed (loc/pose subscribed keep-last 1; lag now <= 0.015 m); this run: 100/100 SUCCESS;
regression test `test_back_to_back_motions_see_the_newest_pose`. The short version (`test/test_soak_short.py`,
40 plans + 5 motions) asserts all plans answered, < 50 MB RSS growth from the second quarter to the end and no
leaked threads or descriptors.
"""


#: What test/test_faults.py (and the other fault tests) inject; the figures were measured on 2026-12-13 (edit them
#: from the `-s` output of a new run).
FAULTS_TEXT = """
### Faults injected (issues 7 and 23)

`.venv/bin/python -m pytest -q -s test/system/test_faults.py test/system/test_failure_paths.py test/system/test_plan_join.py
test/system/test_mission.py test/choreographer/test_bag.py test/ros/test_fuzz_services.py` (the `-s` prints the measured
figures). None of them depends on the machine's speed: plans that must still be running cannot finish (they wait
until stopped), segments are held in sim time, and each wall-clock bound has an order of magnitude of margin.

| fault | test | what is asserted |
|---|---|---|
| planner process SIGKILLed mid-plan (its plans cannot finish) | `test_faults.py` | PLAN_FAILED by the feedback watchdog (3 s), nothing flown; the next MOVE (trapezoidal) SUCCESS |
| planner stopped (SIGTERM), restarted; SIGKILLed, restarted | `test_faults.py` | unregistered, PLAN_FAILED "not registered"; registered again and planned with (the choreographer resends its parameter request while the dead endpoints linger) |
| solver at its iteration limit; an infeasible horizon | `test_faults.py` | NO_PATH_EXISTS (-6) with the reason, PLAN_FAILED, nothing flown |
| CPU contention, plan deadline 6 s | `test_faults.py` | the remedy pushed through the choreographer (dt 0.5 s, 8 SCP iterations) plans inside the deadline |
| replans refused, the segment's end out of reach, attitude / velocity / rate steps, no controller, no flight-mode entry | `test_failure_paths.py` | REPLAN_FAILED, TOLERANCE_VIOLATION_POSITION_ENDPOINT / _ATTITUDE / _VELOCITY / _OMEGA, CONTROL_FAILED, INVALID_FLIGHT_MODE |
| status before its segment, a disagreeing or missing segment | `test_plan_join.py` | the choreographer waits and flies; PLAN_FAILED naming the counts; the watchdog |
| localization loss mid-segment | `test_mission.py` | the leg aborts, recovery to HOME with the trapezoidal planner, the mission continues |
| recorder SIGKILLed | `test_bag.py` | the bag opens as it is; everything its periodic flush wrote is in it |
| fuzzed parameter services, goal bursts of 200 and 1,000 | `test_fuzz_services.py` | each request accepted exactly as documented, else refused with its reason; one status per goal the node sees |
"""


FLIGHT_SECTION = "## Soak on the flight grid (issue 23)"


def flight_markdown(r: dict[str, Any], command: str) -> str:
    """The short README section of a flight-grid soak (N a range)."""
    s = r["samples"]
    lo, hi = r["num_knots"]
    lines = [FLIGHT_SECTION, "",
             (f"`soak.py` on the flight's grid: {r['plans']} plans straight to the planner node with N cycling "
              f"through {', '.join(r['plan_by_num_knots'])} (cold-start budget `max_time` "
              f"{r['plan_budget_s'] or 'none'}), then {r['motions']} closed-loop MOVEs whose plans cycle through "
              f"the same N, all in one process (`SimSystem` + a plan client), niced, 2 shared CPUs "
              f"(load {r['machine']['load_average_end']} at the end), {r['wall_s']} s. "
              f"Figures: `{r.get('output', 'bench/results/soak_flight_grid.json')}`."), "",
             "```", command, "```", "",
             "| N | plans | SUCCESS | latency p50 s | p90 s | max s |", "|---|---|---|---|---|---|"]
    for n, v in r["plan_by_num_knots"].items():
        lat = v["latency_s"]
        lines.append(f"| {n} | {v['plans']} | {v['success']} | {lat['p50']:.2f} | {lat['p90']:.2f} | {lat['max']:.2f} |")
    lines += ["", "| sample | RSS MB | threads | open fds |", "|---|---|---|---|"]
    for name in ("start", "plans_q2", "plans_q4", "motions_q4", "end", "after_close"):
        if name in s:
            v = s[name]
            lines.append(f"| {name} | {v['rss_mb']:.1f} | {v['threads']} | {v['fds']} |")
    lines += ["", (f"Plans answered {r['plans_answered']}/{r['plans']} ({r['plan_responses']}); motions "
                   f"{r['motion_results']}; RSS {r['rss_growth_mb_start_to_end']:+.1f} MB start to end "
                   f"({r['rss_growth_mb_q2_to_end']:+.1f} MB from the second quarter of the plans); threads "
                   f"{r['threads_start_end'][0]} -> {r['threads_start_end'][1]}, fds {r['fds_start_end'][0]} -> "
                   f"{r['fds_start_end'][1]}. N = {lo}-{hi} here, N = 20 in the issue-7 soak above."), ""]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plans", type=int, default=500)
    ap.add_argument("--motions", type=int, default=100)
    ap.add_argument("--num-knots", type=int, default=20)
    ap.add_argument("--num-knots-range", type=int, nargs=2, metavar=("LO", "HI"),
                    help="cycle N through five values from LO to HI (plans and motions): the flight grid is 400 800")
    ap.add_argument("--plan-budget", type=float, default=10.0,
                    help="planner max_time for the plans and choreographer deadline for the motions, s (0: none)")
    ap.add_argument("--plan-timeout", type=float, default=30.0, help="wait for a plan's status, s")
    ap.add_argument("--motion-timeout", type=float, default=60.0, help="wait for a motion's result, s")
    ap.add_argument("--rtf", type=float, default=50.0, help="simulator real-time factor")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("-o", "--output", default="bench/results/soak.json")
    ap.add_argument("--readme", default="", help="write the '## Soak and faults (issue 7)' section into this file")
    ap.add_argument("--render", default="", help="only rewrite the --readme section from this soak JSON (no run)")
    args = ap.parse_args(argv)
    if args.render:
        r = json.loads(Path(args.render).read_text())
        if isinstance(r["num_knots"], list):
            replace_section(Path(args.readme), FLIGHT_SECTION, flight_markdown(r, r["command"]))
        else:
            replace_section(Path(args.readme), SECTION, markdown(r, r["command"]))
        return 0
    knots = tuple(args.num_knots_range) if args.num_knots_range else args.num_knots
    r = run_soak(args.plans, args.motions, num_knots=knots, rtf=args.rtf, seed=args.seed,
                 plan_timeout_s=args.plan_timeout, motion_timeout_s=args.motion_timeout, plan_budget_s=args.plan_budget,
                 log=lambda s: print(s, flush=True))
    command = "nice -n 10 .venv/bin/python bench/soak.py " + " ".join(argv if argv is not None else sys.argv[1:])
    r["command"] = command
    r["output"] = args.output
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=2) + "\n")
    print(json.dumps({k: r[k] for k in ("plans_answered", "plan_responses", "motion_results", "plan_latency_s",
                                        "motion_latency_s", "rss_growth_mb_start_to_end", "threads_start_end",
                                        "fds_start_end", "wall_s")}))
    if args.readme and args.num_knots_range:
        replace_section(Path(args.readme), FLIGHT_SECTION, flight_markdown(r, command))
    elif args.readme:
        replace_section(Path(args.readme), SECTION, markdown(r, command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
