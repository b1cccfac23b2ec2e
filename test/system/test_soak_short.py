"""Short soak (issue 7): 40 plans through the planner node and 5 closed-loop motions in this process.

The long version is the benchmark command ``bench/soak.py`` (500 plans + 100 motions, figures in
bench/README.md). Here: every plan is answered, no RSS growth beyond a generous bound between the
second quarter of the plans and the end, no leaked Python threads, OS threads or file descriptors;
no latency bound (a figure of the machine, not of the code).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from ros_helpers import hard_timeout

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]


def _soak_module():
    spec = importlib.util.spec_from_file_location("bench_soak", ROOT / "bench" / "soak.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_short_soak_no_growth_no_leaks_all_answered():
    soak = _soak_module()
    with hard_timeout(100):
        r = soak.run_soak(plans=40, motions=5, num_knots=20, rtf=50.0, seed=11)
    assert r["plans_answered"] == 40, r["plan_responses"]
    assert r["plan_responses"].get("1", 0) >= 36, (r["plan_responses"], r["plan_failure_examples"])
    assert r["motion_results"].get("SUCCESS", 0) == 5, r["motion_results"]
    s = r["samples"]
    assert r["rss_growth_mb_q2_to_end"] < 50.0, s
    assert s["end"]["python_threads"] == s["start"]["python_threads"], s
    assert s["end"]["threads"] <= s["start"]["threads"] + 2, s  # small slack: DDS may start a helper lazily
    assert s["end"]["fds"] <= s["start"]["fds"] + 2, s
    # after the system closes, its threads and sockets are gone again
    assert s["after_close"]["python_threads"] <= s["start"]["python_threads"], s
    # latencies are the benchmark's figures (bench/soak.py), not asserted: they measure the machine
    assert r["plan_latency_s"]["n"] == 40 and r["motion_latency_s"]["n"] == 5


def test_back_to_back_motions_see_the_newest_pose():
    """At 50x real time the pose stream outruns a busy executor: the choreographer must judge each new goal
    against the newest loc/pose (keep-last 1), not one queued from before the last flight, which turned the
    next MOVE into a false ALREADY_THERE (3 of 30 back-to-back moves before the fix). The lag is read from
    the first pose the choreographer takes in after each result: with keep-last 1 that is the newest one;
    read at the result itself it could be the pose of a few ms (wall) before, a few cm at 50x (6.5 cm once
    on a fresh clone)."""
    import time

    import numpy as np
    from ros_helpers import wait_for

    from choreographer_sim.codes import MotionResponse
    from choreographer_sim.ros.system import SimSystem
    from planner_scp.ros.env import reserve_domain_id

    soak = _soak_module()
    lags = []
    with (hard_timeout(90), reserve_domain_id() as lease,
          SimSystem(domain_id=lease.domain_id, record=False, planner_params={"num_knots": 20},
                    simulator_params={"real_time_factor": 50.0, "telemetry_rate_hz": 5.0}) as system):
        system.wait_ready()
        for j in range(1, 13):
            code, message, _ = system.move([soak.MOTION_B if j % 2 else soak.MOTION_A], timeout_s=60)
            assert code == MotionResponse.SUCCESS, (j, message)
            done = time.monotonic()
            # a pose received after the result, and (what current_pose asks) stamped after the flight ended
            wait_for(lambda done=done: (system.choreographer.pose_received_at() or 0.0) > done
                     and system.choreographer.current_pose() is not None, 5.0, "a pose after the result")
            lags.append(float(np.linalg.norm(system.choreographer.current_pose()[0] - system.simulator.truth()[0:3])))
    assert max(lags) < 0.05, lags  # the already-there tolerance (tolerance_pos)
