"""Post-flight analysis on a synthetic bag written with rosbags (no ROS needed): the table equals
statistics recomputed here from the bag's planner status messages; corrupt bags name the file."""

import json
import math

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from choreographer_sim.analysis.flightlog import BagError, read_bags
from choreographer_sim.analysis.report import analyze

STORE = get_typestore(Stores.ROS2_KILTED)
T = STORE.types


def _time(t):
    return T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=round((t - int(t)) * 1e9))


def _header(t, frame="world"):
    return T["std_msgs/msg/Header"](stamp=_time(t), frame_id=frame)


def _status(name, message, values):
    kv = [T["diagnostic_msgs/msg/KeyValue"](key=k, value=str(v)) for k, v in values.items()]
    return T["diagnostic_msgs/msg/DiagnosticStatus"](level=b"\x00"[0], name=name, message=message, hardware_id="",
                                                       values=kv)


def _path(t0, points):
    poses = []
    for i, p in enumerate(points):
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                                           orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        poses.append(T["geometry_msgs/msg/PoseStamped"](header=_header(t0 + i), pose=pose))
    return T["nav_msgs/msg/Path"](header=_header(t0), poses=poses)


def _segment(goal_t, points):
    pts = []
    for i, p in enumerate(points):
        tf = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
                                              rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        zero = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
        pts.append(T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
            transforms=[tf], velocities=[zero], accelerations=[zero],
            time_from_start=T["builtin_interfaces/msg/Duration"](sec=i, nanosec=0)))
    return T["trajectory_msgs/msg/MultiDOFJointTrajectory"](header=_header(goal_t), joint_names=["body"], points=pts)


def _pose(t, p):
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                                       orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    return T["geometry_msgs/msg/PoseStamped"](header=_header(t), pose=pose)


PLANS = [  # trajectory, category, mode, qp, cost, solve time
    ("T1", "TransOnly", "cold", 2000, 0.60, 1.0), ("T1", "TransOnly", "warm", 1900, 0.61, 0.9),
    ("T2", "Trans+RotOnly", "cold", 800, 0.010, 0.5), ("T2", "Trans+RotOnly", "warm", 300, 0.011, 0.2),
    ("T3", "Obs_Seen", "cold", 4000, 0.50, 2.0), ("T3", "Obs_Seen", "warm", 2500, 0.40, 1.2),
    ("T4", "Obs_Seen", "cold", 3000, 0.55, 1.6), ("T4", "Obs_Seen", "warm", 2000, 0.50, 1.0),
]


def write_bag(path):
    topics = {"/mission/event": "diagnostic_msgs/msg/DiagnosticStatus",
              "/mob/planner_scp/plan/status": "diagnostic_msgs/msg/DiagnosticStatus",
              "/mob/planner_scp/plan/initial_guess": "nav_msgs/msg/Path",
              "/mob/planner_scp/plan/result": "trajectory_msgs/msg/MultiDOFJointTrajectory",
              "/loc/truth/pose": "geometry_msgs/msg/PoseStamped"}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, m, typestore=STORE) for t, m in topics.items()}

        def put(topic, t, msg):
            w.write(conns[topic], int(t * 1e9), STORE.serialize_cdr(msg, topics[topic]))

        t = 100.0
        for traj, cat, mode, qp, cost, st in PLANS:
            put("/mission/event", t, _status("mission", "leg", {"event": "leg_start", "trajectory": traj,
                                                               "category": cat, "mode": mode, "leg": 0}))
            pts = [(11.0 + 0.1 * i, -7.0, 5.0) for i in range(5)]
            put("/mob/planner_scp/plan/initial_guess", t + 0.5, _path(t, pts))
            put("/mob/planner_scp/plan/result", t + 0.5, _segment(t, pts))
            put("/mob/planner_scp/plan/status", t + 0.6, _status("planner_scp", "converged", {
                "goal_id": f"{int(t)}.000000000", "response": 1, "qp_iterations": qp, "scp_iterations": 3,
                "cost": cost, "solve_time_s": st, "initial_guess": "nn" if mode == "warm" else "cold"}))
            for k in range(5):
                put("/loc/truth/pose", t + 1 + k, _pose(t + 1 + k, (11.0 + 0.1 * k, -7.0 + 0.01, 5.0)))
            put("/mission/event", t + 7, _status("mission", "leg", {"event": "leg_end", "trajectory": traj,
                                                                   "motion_response": 1}))
            t += 10
        # a planner status outside any leg (e.g. a fallback) is not labelled
        put("/mob/planner_scp/plan/status", t, _status("planner_scp", "x", {"goal_id": "1.0", "response": -6}))


def test_table_matches_status_messages(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag)
    summary = analyze([bag], tmp_path / "report")
    out = tmp_path / "report"
    for name in ("table1.md", "table1.csv", "iterations.png", "paired.png", "report.html", "tracking.json"):
        assert (out / name).stat().st_size > 0
    assert len(list((out / "trajectories").glob("*.png"))) == 4
    # recompute from the raw plan list
    for cat in ("TransOnly", "Trans+RotOnly", "Obs_Seen"):
        for mode in ("cold", "warm"):
            rows = [p for p in PLANS if p[1] == cat and p[2] == mode]
            cell = summary["table1"][f"{cat}|{mode}"]
            assert cell["n"] == len(rows)
            assert cell["qp_iterations"] == pytest.approx(np.mean([r[3] for r in rows]))
            assert cell["cost"] == pytest.approx(np.mean([r[4] for r in rows]))
    assert summary["table1"]["Obs_OOD|cold"]["n"] == 0
    red = summary["paired_reduction"]["Obs_Seen"]
    assert red["n"] == 2 and red["mean_reduction"] == pytest.approx(np.mean([1500 / 4000, 1000 / 3000]))
    assert summary["plans"] == 9 and summary["labelled_plans"] == 8
    track = json.loads((out / "tracking.json").read_text())
    assert len(track) == 8 and all(abs(t["position_error_max_m"] - 0.01) < 1e-6 for t in track)
    assert "Obs_Seen" in (out / "table1.md").read_text()


def test_several_bags_combine(tmp_path):
    write_bag(tmp_path / "a")
    write_bag(tmp_path / "b")
    summary = analyze([tmp_path / "a", tmp_path / "b"], tmp_path / "r")
    assert summary["table1"]["Obs_Seen|warm"]["n"] == 4 and len(summary["bags"]) == 2


def test_corrupt_bag_names_the_file(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError) as err:
        read_bags([bag])
    assert str(bag) in str(err.value)
    with pytest.raises(BagError, match="no such bag"):
        read_bags([tmp_path / "missing"])
    assert math.isfinite(err.value.messages_read)
