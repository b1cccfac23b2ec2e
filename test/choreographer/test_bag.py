"""rosbag2/MCAP logging: the writer, crash safety under SIGKILL, repair of a torn file, never overwriting."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from ros_helpers import hard_timeout, wait_for
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from choreographer_sim.bag import BagWriter, main, repair
from choreographer_sim.ros.recorder import message_definition
from planner_scp.ros.env import loopback_environment, reserve_domain_id

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
STORE = get_typestore(Stores.ROS2_KILTED)
POSE = "geometry_msgs/msg/PoseStamped"
STATUS = "diagnostic_msgs/msg/DiagnosticStatus"
_INF = {"sec": 9223372036, "nsec": 854775807}
QOS = {"history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile", "deadline": _INF,
       "lifespan": _INF, "liveliness": "automatic", "liveliness_lease_duration": _INF,
       "avoid_ros_namespace_conventions": False}


def pose_bytes(x: float) -> bytes:
    T = STORE.types
    msg = T[POSE](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2),
                                                 frame_id="world"),
                  pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
                                                   orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                                                  w=1.0)))
    return bytes(STORE.serialize_cdr(msg, POSE))


def status_bytes(text: str) -> bytes:
    T = STORE.types
    msg = T[STATUS](level=0, name="n", message=text, hardware_id="h", values=[])
    return bytes(STORE.serialize_cdr(msg, STATUS))


def new_writer(root: Path, run_id: str) -> BagWriter:
    w = BagWriter(root, run_id)
    w.add_topic("/loc/pose", POSE, message_definition(POSE), STORE.hash_rihs01(POSE), [QOS])
    w.add_topic("/mob/motion/result", STATUS, message_definition(STATUS), STORE.hash_rihs01(STATUS))
    return w


def read(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def test_writer_round_trip_and_never_overwrite(tmp_path: Path):
    w = new_writer(tmp_path, "r1")
    for i in range(20):
        w.write("/loc/pose", pose_bytes(float(i)), 1_000 + i, 900 + i, i)
    w.write("/mob/motion/result", status_bytes("done"), 2_000)
    w.close()
    msgs = read(tmp_path / "r1")
    assert [m.pose.position.x for m in msgs["/loc/pose"]] == [float(i) for i in range(20)]
    assert msgs["/mob/motion/result"][0].message == "done"
    meta = yaml.safe_load((tmp_path / "r1" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["message_count"] == 21 and meta["relative_file_paths"] == ["r1_0.mcap"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {"/loc/pose": 20, "/mob/motion/result": 1}
    assert meta["custom_data"] == {"run_id": "r1", "complete": "true"}
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path, "r1")
    assert len(list((tmp_path / "r1").iterdir())) == 2  # metadata.yaml and the .mcap, untouched


def test_flushed_bag_opens_without_close_and_loses_only_the_unflushed_part(tmp_path: Path):
    w = new_writer(tmp_path, "r2")
    for i in range(10):
        w.write("/loc/pose", pose_bytes(float(i)), 1_000 + i)
    w.flush()
    for i in range(10, 15):
        w.write("/loc/pose", pose_bytes(float(i)), 1_000 + i)  # buffered, like the last second of a killed run
    xs = [m.pose.position.x for m in read(tmp_path / "r2")["/loc/pose"]]
    assert xs == [float(i) for i in range(10)]
    w.flush()
    assert len(read(tmp_path / "r2")["/loc/pose"]) == 15
    w.close()
    assert len(read(tmp_path / "r2")["/loc/pose"]) == 15


def test_repair_of_a_torn_file(tmp_path: Path, capsys):
    w = new_writer(tmp_path, "r3")
    for chunk in range(3):
        for i in range(10):
            w.write("/loc/pose", pose_bytes(float(10 * chunk + i)), 1_000 + 10 * chunk + i)
        w.flush()
    w._writer.flush()
    path = tmp_path / "r3" / "r3_0.mcap"
    size = path.stat().st_size
    with path.open("r+b") as fh:  # tear the last record as a kill in the middle of a write would
        fh.truncate(size - 7)
    with pytest.raises(Exception):  # noqa: B017 - rosbags raises its own reader error
        read(tmp_path / "r3")
    assert main(["repair", str(tmp_path / "r3")]) == 0
    assert "30 messages" in capsys.readouterr().out
    xs = [m.pose.position.x for m in read(tmp_path / "r3")["/loc/pose"]]
    assert xs == [float(i) for i in range(30)]
    meta = yaml.safe_load((tmp_path / "r3" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 30 and meta["custom_data"]["repaired"] == "true"
    assert repair(tmp_path / "r3").messages == 30  # idempotent on a complete file


CHILD = """
import sys, time
from planner_scp.ros.runtime import RosRuntime
from choreographer_sim.ros.recorder import RecorderNode
from geometry_msgs.msg import PoseStamped
import rclpy
rt = RosRuntime(domain_id=int(sys.argv[3]))
rec = rt.add(RecorderNode(sys.argv[1], sys.argv[2], context=rt.context))
talker = rt.add(rclpy.create_node("talker", context=rt.context))
pub = talker.create_publisher(PoseStamped, "loc/pose", 10)
t0 = time.time()
while not rec.recording("/loc/pose"):
    time.sleep(0.01)
    if time.time() - t0 > 10:
        sys.exit(3)
print("READY", flush=True)
i = 0
while True:
    m = PoseStamped()
    m.header.frame_id = "world"
    m.pose.position.x = float(i)
    pub.publish(m)
    print(i, flush=True)
    i += 1
    time.sleep(0.02)
"""


def _flushed(bag: Path, topic: str) -> int:
    """Messages of ``topic`` that the last flush wrote (metadata.yaml is replaced atomically at each flush)."""
    try:
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError):
        return 0
    return next((t["message_count"] for t in meta["topics_with_message_count"]
                 if t["topic_metadata"]["name"] == topic), 0)


def test_a_recorder_killed_with_sigkill_leaves_a_readable_bag(tmp_path: Path):
    """Whatever the publishing rate and the machine's speed: every message a flush wrote before the
    SIGKILL is in the bag, in order, and the bag opens as it is. The kill lands right after the
    recorder's own periodic flush has been seen twice (the test reads the flushed counts from
    metadata.yaml, which every flush rewrites)."""
    bag = tmp_path / "killed"
    with hard_timeout(60), reserve_domain_id() as lease:
        env = loopback_environment(lease.domain_id)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        proc = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path), "killed", str(lease.domain_id)],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            assert proc.stdout.readline().strip() == "READY"
            first = wait_for(lambda: _flushed(bag, "/loc/pose"), 30.0, "a first flush with poses")
            flushed = wait_for(lambda: (n := _flushed(bag, "/loc/pose")) > first and n, 30.0, "a second flush")
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
        published = int(proc.stdout.read().split()[-1]) + 1  # the child prints each index it publishes
    xs = [m.pose.position.x for m in read(bag)["/loc/pose"]]  # opens as it is, no repair
    assert xs == [float(i) for i in range(len(xs))]  # in order, nothing missing in the middle
    assert flushed <= len(xs) <= published, (flushed, len(xs), published)  # all that was flushed survived
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["custom_data"]["complete"] == "false"
