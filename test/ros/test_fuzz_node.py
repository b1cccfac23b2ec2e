"""Fuzzing client against the planner node (real rclpy, loopback): malformed and extreme goals,
duplicated and reordered stamps, a goal flood. Nothing crashes or hangs, every goal gets a status
with a documented Astrobee Plan code, and the node still plans correctly afterwards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ros_helpers import GOAL, START, hard_timeout, wait_for
from test_planner_node import Harness

from planner_scp.ros import convert as rc
from planner_scp.ros.env import reserve_domain_id
from planner_scp.ros.interface import PlanResponse
from planner_scp.ros.runtime import RosRuntime

pytestmark = pytest.mark.ros

DOCUMENTED = {int(c) for c in PlanResponse}
BAD = [float("nan"), float("inf"), -float("inf"), 1e30, -1e30, 0.0]


def _cases(rng: np.random.Generator, n: int) -> list[tuple[list, str]]:
    cases = []
    for _ in range(n):
        kind = int(rng.integers(8))
        p = [list(START[0]), list(START[1])]
        g = [list(GOAL[0]), list(GOAL[1])]
        frame = "world"
        if kind == 0:
            g[0][int(rng.integers(3))] = BAD[int(rng.integers(len(BAD)))]
        elif kind == 1:
            g[1] = [0.0, 0.0, 0.0, 0.0] if rng.random() < 0.5 else list(rng.normal(size=4) * 3)
        elif kind == 2:
            frame = str(rng.choice(["body", "map", "", "world ", "WORLD"]))
        elif kind == 3:
            p[0] = list(rng.uniform(-1e6, 1e6, size=3))
        elif kind == 4:
            g[1] = [BAD[int(rng.integers(len(BAD)))]] * 4
        elif kind == 5:
            cases.append(([], frame))
            continue
        elif kind == 6:
            cases.append(([tuple(map(tuple, p))], frame))
            continue
        poses = [(tuple(p[0]), tuple(p[1])), (tuple(g[0]), tuple(g[1]))]
        cases.append((poses, frame))
    return cases


def test_fuzzed_goals_all_answered_then_node_still_plans():
    rng = np.random.default_rng(7)
    with hard_timeout(170), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=20)
        sent = []
        for poses, frame in _cases(rng, 40):
            gid = h.send(poses, frame)
            sent.append(gid)
            st = h.status(gid, timeout_s=30)
            assert int(st["response"]) in DOCUMENTED and st["_message"], st
            assert int(st["response"]) != 1 or all(math.isfinite(v) for pose in poses for v in (*pose[0], *pose[1]))
        # 1000 poses: intermediate states are ignored, the plan goes from the first to the last
        many = [START] + [((10.9 + 1e-4 * i, -7.0, 4.9), START[1]) for i in range(998)] + [GOAL]
        st = h.status(h.send(many), timeout_s=60)
        assert st["response"] == "1" and st.get("ignored_waypoints") == "998"
        # duplicated stamp: the repeat is answered too (never a silent drop)
        h._ns -= 1_000_000
        dup = h.send([START, GOAL])
        wait_for(lambda: len(h.statuses(dup)) >= 1, 30, "status of the duplicated goal")
        # a flood of 60 goals: each new one preempts the last; all are answered, the last succeeds
        flood = [h.send([START, GOAL]) for _ in range(60)]
        wait_for(lambda: all(h.statuses(g) for g in flood), 90, "statuses of the flood")
        codes = [int(h.statuses(g)[0]["response"]) for g in flood]
        assert set(codes) <= DOCUMENTED and codes[-1] == 1
        assert codes.count(int(PlanResponse.PREEMPTED)) >= 1
        # reordered stamps: an older stamp after a newer one is still a goal of its own
        h._ns += 10_000_000
        newer = h.send([START, GOAL])
        h._ns -= 5_000_000
        older = h.send([START, GOAL])
        wait_for(lambda: h.statuses(newer) and h.statuses(older), 60, "statuses of reordered goals")
        # and the node still plans correctly
        final = h.send([START, GOAL])
        st, seg = h.answer(final, timeout_s=30)  # status and segment joined (docs/ros_interface.md)
        assert st["response"] == "1"
        assert len(seg.points) > 2 and rc.goal_id_of(seg.header.stamp) is not None
