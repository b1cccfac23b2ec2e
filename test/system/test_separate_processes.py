"""The stand-in stack the ROS way: one process per node (the installed executables), on a private domain.

recorder, planner_scp, planner_trapezoidal, simulator and choreographer are started as separate
processes with ROS_DOMAIN_ID = a reserved id and the loopback profile; the test process sends one
MOVE and waits for its result; then the nodes are stopped (SIGINT), the recorder last, and the bag
must hold the whole flight: the plan, the control goal to the simulator over gnc/control, the flown
poses, and /clock at the rate the simulator publishes it (clock_rate_hz of sim time).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import hard_timeout, make_collector, wait_for

from planner_scp.ros import env as ros_env

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
CLOCK_HZ = 10.0
NODES = {  # executable: arguments (coarse grid, a fast simulator, few telemetry messages)
    "recorder": [],
    "planner_scp": ["--ros-args", "-p", "num_knots:=20", "-p", "initial_guess:=cold"],
    "planner_trapezoidal": [],
    "simulator": ["--ros-args", "-p", "real_time_factor:=10.0", "-p", "telemetry_rate_hz:=5.0",
                  "-p", f"clock_rate_hz:={CLOCK_HZ}"],
    "choreographer": [],
}
GOAL = ((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))


def _command(name: str) -> list[str]:
    exe = BIN / name
    if exe.is_file():  # the installed console script (what ros2 run starts)
        return [str(exe)]
    module, func = {"planner_scp": ("planner_scp.ros.node", "main")}.get(
        name, ("choreographer_sim.ros.nodes", {"planner_trapezoidal": "trapezoidal_main"}.get(name, f"{name}_main")))
    return [sys.executable, "-c", f"import sys; from {module} import {func}; sys.exit({func}())"]


def _read(bag: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def test_separate_processes_fly_a_move_into_a_bag(tmp_path):
    from diagnostic_msgs.msg import KeyValue
    from geometry_msgs.msg import PoseStamped

    from choreographer_sim.ros.system import MotionClient
    from planner_scp.ros.qos import LATCHED_SUB, RELIABLE
    from planner_scp.ros.runtime import RosRuntime

    procs: dict[str, subprocess.Popen] = {}
    with hard_timeout(150), ros_env.reserve_domain_id() as lease:
        env = ros_env.loopback_environment(lease.domain_id)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        logs = {}
        try:
            for name, args in NODES.items():
                extra = ["--bag-dir", str(tmp_path / "bags"), "--run-id", "separate"] if name == "recorder" else []
                logs[name] = (tmp_path / f"{name}.log").open("w")
                procs[name] = subprocess.Popen([*_command(name), *extra, *args], env=env, stdout=logs[name],
                                               stderr=subprocess.STDOUT, cwd=tmp_path)
            with RosRuntime(domain_id=lease.domain_id) as rt:
                client = rt.add(MotionClient(context=rt.context))
                seen = rt.add(make_collector(rt.context, {"/mob/planner/register": (KeyValue, LATCHED_SUB),
                                                          "/loc/pose": (PoseStamped, RELIABLE)}))
                wait_for(lambda: {m.key for m in seen.get("/mob/planner/register") if m.value} >= {"scp", "trapezoidal"},
                         60, "both planners to register")
                wait_for(lambda: seen.get("/loc/pose"), 30, "the simulator's loc/pose")
                wait_for(lambda: client._pub.get_subscription_count() >= 2, 30, "choreographer and recorder")
                # the recorder subscribes to a topic once it has discovered it: to the planner's result topic
                # (its subscription and the choreographer's) before the move, or the bag can miss the result
                wait_for(lambda: client.count_subscribers("/mob/planner_scp/plan/result") >= 2, 30,
                         "the recorder on the planner's result topic")
                # ...and on the control topics the choreographer and the simulator publish once per segment
                # (each has one subscriber besides the recorder: the simulator, the choreographer)
                for topic in ("/gnc/control/goal", "/gnc/control/result"):
                    wait_for(lambda topic=topic: client.count_subscribers(topic) >= 2, 30, f"the recorder on {topic}")
                # the collector above seeing both registrations does not mean the choreographer (another
                # process) has: until it has, a MOVE is refused "not registered"; ask again then
                deadline = time.monotonic() + 60
                while True:
                    code, message, values = client.wait_result(client.send_move([GOAL]), 60)
                    if "is not registered" not in message or time.monotonic() > deadline:
                        break
                    time.sleep(0.5)
            assert code == 1, (message, values)
            assert values["planner"] == "scp" and values["plan_num_knots"] == "20"
            # stop the nodes, the recorder last, so that it records everything they published
            for name in NODES:
                if name != "recorder":
                    procs[name].send_signal(signal.SIGINT)
            for name in NODES:
                if name != "recorder":
                    assert procs[name].wait(30) == 0, (tmp_path / f"{name}.log").read_text()[-2000:]
            procs["recorder"].send_signal(signal.SIGINT)
            assert procs["recorder"].wait(30) == 0
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait(10)
            for f in logs.values():
                f.close()
        for name in NODES:  # every node started in the environment the test chose
            assert f"ROS_DOMAIN_ID={lease.domain_id}" in (tmp_path / f"{name}.log").read_text(), name
    bag = _read(tmp_path / "bags" / "separate")
    # the moves refused 'not registered' before the choreographer saw the planners are in the bag too
    results = [m for m in bag["/mob/motion/result"]]
    assert [kv.value for kv in results[-1].values if kv.key == "response"] == ["1"]
    assert len(bag["/gnc/control/goal"]) == 1 and bag["/gnc/control/result"] and bag["/gnc/control/feedback"]
    assert bag["/mob/planner_scp/plan/result"] and bag["/loc/truth/pose"]
    # /clock: every message the simulator published, CLOCK_HZ per sim second, in order
    clock = np.array([m.clock.sec + 1e-9 * m.clock.nanosec for m in bag["/clock"]])
    assert np.all(np.diff(clock) > 0)
    expected = (clock[-1] - clock[0]) * CLOCK_HZ + 1
    assert len(clock) >= 50 and abs(len(clock) - expected) <= 0.02 * expected + 1, (len(clock), expected)
    last = max(bag["/loc/truth/pose"], key=lambda m: (m.header.stamp.sec, m.header.stamp.nanosec)).pose.position
    assert np.linalg.norm(np.subtract([last.x, last.y, last.z], GOAL[0])) < 0.1  # it flew there


STUCK_NODE = """
import os, signal, sys, time
from rclpy.node import Node
from choreographer_sim.ros import nodes
nodes.SHUTDOWN_GRACE_S = 1.0

class Stuck(Node):
    def __init__(self, context):
        super().__init__("stuck_teardown", context=context)
        self.create_timer(0.2, self._once)

    def _once(self):  # runs only once the node spins, i.e. after its signal handlers are in place
        print("spinning", flush=True)
        os.kill(os.getpid(), signal.SIGINT)

    def destroy_node(self):
        time.sleep(120)

sys.exit(nodes.spin_node("stuck", Stuck, []))
"""


@pytest.mark.ros
def test_a_node_whose_teardown_hangs_still_exits_with_its_stacks_in_the_log():
    with ros_env.reserve_domain_id() as lease:
        env = ros_env.loopback_environment(lease.domain_id)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        # without the watchdog the 120 s teardown outlives the timeout and the run raises TimeoutExpired
        proc = subprocess.run([sys.executable, "-c", STUCK_NODE], env=env, capture_output=True, text=True, timeout=60,
                              check=False)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "spinning" in proc.stdout and "destroy_node" in proc.stderr  # the stuck frame is in the dump
