"""Post-flight analysis on a synthetic bag written with rosbags (no ROS needed): the table equals
statistics recomputed here from the bag's planner status messages; the tracking error of a flown path
that is a known offset of its plan comes out to the millimetre, from each leg's own control window in
sim time (the bag's log times lag and jitter, as a busy recorder's do); with the truth stripped from the
bag the same table and the estimate's tracking; corrupt bags name the file."""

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


def _vec3(x=0.0, y=0.0, z=0.0):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def _segment(stamp_t, points, speed=0.0):
    """Setpoints 1 s apart moving along x at ``speed`` (the last at rest), as the planner and the controller
    publish them."""
    pts = []
    for i, p in enumerate(points):
        tf = T["geometry_msgs/msg/Transform"](translation=_vec3(*p),
                                              rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        v = speed if i < len(points) - 1 else 0.0
        vel = T["geometry_msgs/msg/Twist"](linear=_vec3(v), angular=_vec3())
        zero = T["geometry_msgs/msg/Twist"](linear=_vec3(), angular=_vec3())
        pts.append(T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
            transforms=[tf], velocities=[vel], accelerations=[zero],
            time_from_start=T["builtin_interfaces/msg/Duration"](sec=i, nanosec=0)))
    return T["trajectory_msgs/msg/MultiDOFJointTrajectory"](header=_header(stamp_t), joint_names=["body"], points=pts)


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


#: the flown path = the plan + TRUTH_OFFSET (truth) or + ESTIMATE_OFFSET (loc/pose); the plan moves along x, so
#: an along-track offset is what only a time-aligned comparison sees (the nearest point of the path is closer)
TRUTH_OFFSET = np.array([0.004, 0.007, 0.0])
ESTIMATE_OFFSET = np.array([0.012, 0.0, -0.005])
SIM_EPOCH = 5000.0  # sim-time stamps run far from the log times (faster than real time they run ahead)
SPEED = 0.1


def write_bag(path, with_truth=True, name_plans=False, late=()):
    """``name_plans``: each leg_end names its plan goal (``plan_goal_ids``, as the mission runner writes it);
    ``late``: the (trajectory, mode) legs whose status the recorder takes only after their leg_end."""
    topics = {"/mission/event": "diagnostic_msgs/msg/DiagnosticStatus",
              "/mob/planner_scp/plan/status": "diagnostic_msgs/msg/DiagnosticStatus",
              "/mob/planner_scp/plan/initial_guess": "nav_msgs/msg/Path",
              "/mob/planner_scp/plan/result": "trajectory_msgs/msg/MultiDOFJointTrajectory",
              "/gnc/ctl/segment": "trajectory_msgs/msg/MultiDOFJointTrajectory",
              "/mob/motion/result": "diagnostic_msgs/msg/DiagnosticStatus",
              "/loc/pose": "geometry_msgs/msg/PoseStamped", "/gnc/ekf": "nav_msgs/msg/Odometry"}
    if with_truth:
        topics["/loc/truth/pose"] = "geometry_msgs/msg/PoseStamped"
    rng = np.random.default_rng(3)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, m, typestore=STORE) for t, m in topics.items()}

        def put(topic, t, msg):
            w.write(conns[topic], int(t * 1e9), STORE.serialize_cdr(msg, topics[topic]))

        t = 100.0
        for n, (traj, cat, mode, qp, cost, st) in enumerate(PLANS):
            put("/mission/event", t, _status("mission", "leg", {"event": "leg_start", "trajectory": traj,
                                                               "category": cat, "mode": mode, "leg": 0}))
            pts = [(11.0 + SPEED * i, -7.0, 5.0) for i in range(5)]
            goal = f"{int(t)}.000000000"
            put("/mob/planner_scp/plan/initial_guess", t + 0.5, _path(t, pts))
            put("/mob/planner_scp/plan/result", t + 0.5, _segment(t, pts, SPEED))
            put("/mob/planner_scp/plan/status", t + (7.5 if (traj, mode) in late else 0.6), _status(
                "planner_scp", "converged", {
                "goal_id": goal, "response": 1, "qp_iterations": qp, "scp_iterations": 3, "newton_steps": qp // 100,
                "cost": cost, "solve_time_s": st, "initial_guess": "nn" if mode == "warm" else "cold"}))
            start = SIM_EPOCH + 20.0 * n + 0.3  # the controller's start, sim time
            put("/gnc/ctl/segment", t + 0.7, _segment(start, pts, SPEED))
            for k in range(25):  # the flight, 0.2 s apart in sim time, received up to 4 s late (log time)
                ts = start + 0.2 * k
                ref = np.array([11.0 + SPEED * min(0.2 * k, 4.0), -7.0, 5.0])
                log_t = t + 1.0 + 0.2 * k * 0.5 + rng.uniform(0.0, 4.0)
                if with_truth:
                    put("/loc/truth/pose", log_t, _pose(ts, ref + TRUTH_OFFSET))
                put("/loc/pose", log_t, _pose(ts, ref + ESTIMATE_OFFSET))
                est = _pose(ts, ref + ESTIMATE_OFFSET)
                cov = T["geometry_msgs/msg/PoseWithCovariance"](pose=est.pose, covariance=np.zeros(36))
                twist = T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=_vec3(), angular=_vec3()), covariance=np.zeros(36))
                put("/gnc/ekf", log_t, T["nav_msgs/msg/Odometry"](header=est.header, child_frame_id="body", pose=cov,
                                                                  twist=twist))
            for ts in (start - 3.0, start + 10.0):  # hovering before and after, outside the window
                if with_truth:
                    put("/loc/truth/pose", t + 0.2, _pose(ts, (10.0, -7.0, 5.0)))
                put("/loc/pose", t + 0.2, _pose(ts, (10.0, -7.0, 5.0)))
            motion = f"{int(t)}.500000000"
            put("/mob/motion/result", t + 6.5, _status("choreographer", "Motion completed successfully", {
                "goal_id": motion, "response": 1, "plan_goal_id": goal,
                "control_start_stamp": f"{int(start)}.{round((start % 1) * 1e9):09d}",
                "control_end_stamp": f"{int(start + 4.8)}.{round(((start + 4.8) % 1) * 1e9):09d}"}))
            end = {"event": "leg_end", "trajectory": traj, "motion_response": 1, "motion_goal_id": motion}
            if name_plans:
                end["plan_goal_ids"] = goal
                # a status of some other goal inside this leg's window: not one of the leg's plans
                put("/mob/planner_scp/plan/status", t + 0.65, _status("planner_scp", "stale", {
                    "goal_id": f"{int(t)}.250000000", "response": 1, "qp_iterations": 99999}))
            put("/mission/event", t + 7, _status("mission", "leg", end))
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
            assert cell["qp_iterations_median"] == pytest.approx(np.median([r[3] for r in rows]))
            assert cell["newton_steps"] == pytest.approx(np.mean([r[3] // 100 for r in rows]))
            assert cell["cost"] == pytest.approx(np.mean([r[4] for r in rows]))
    assert summary["table1"]["Obs_OOD|cold"]["n"] == 0
    red = summary["paired_reduction"]["Obs_Seen"]
    assert red["n"] == 2 and red["mean_reduction"] == pytest.approx(np.mean([1500 / 4000, 1000 / 3000]))
    assert summary["plans"] == 9 and summary["labelled_plans"] == 8
    track = json.loads((out / "tracking.json").read_text())
    # the flown path is the plan + TRUTH_OFFSET at every instant: the error is its norm, to the millimetre
    # (slicing by log time would take samples of other legs, a nearest-point error would see 0.007 m)
    assert len(track) == 8 and all(t["samples"] == 25 and t["flown_source"] == "/loc/truth/pose" for t in track)
    for t in track:
        assert abs(t["position_error_max_m"] - np.linalg.norm(TRUTH_OFFSET)) < 1e-3, t
        assert abs(t["position_error_rms_m"] - np.linalg.norm(TRUTH_OFFSET)) < 1e-3, t
    assert "Obs_Seen" in (out / "table1.md").read_text()
    assert summary["flown_source"] == {str(bag): "/loc/truth/pose"}


def _copy_without(src, dst, *topics):
    """A copy of a bag without some topics (rosbags)."""
    from rosbags.rosbag2 import Reader

    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=STORE)
                 for c in reader.connections if c.topic not in topics}
        for conn, stamp, data in reader.messages():
            if conn.id in conns:
                writer.write(conns[conn.id], stamp, data)


def test_without_truth_the_estimate_gives_table_and_tracking(tmp_path):
    """A real robot's bag has no /loc/truth/pose: strip it, and Table I is the same and tracking comes from
    loc/pose (and from gnc/ekf where loc/pose is absent too)."""
    write_bag(tmp_path / "full")
    _copy_without(tmp_path / "full", tmp_path / "no_truth", "/loc/truth/pose")
    full = analyze([tmp_path / "full"], tmp_path / "r_full")
    stripped = analyze([tmp_path / "no_truth"], tmp_path / "r_no_truth")
    assert stripped["table1"] == full["table1"] and stripped["plans"] == full["plans"]
    assert "/loc/truth/pose" not in stripped["topic_counts"]
    track = json.loads((tmp_path / "r_no_truth" / "tracking.json").read_text())
    assert len(track) == 8 and all(t["flown_source"] == "/loc/pose" for t in track)
    for t in track:
        assert abs(t["position_error_max_m"] - np.linalg.norm(ESTIMATE_OFFSET)) < 1e-3, t
    assert len(list((tmp_path / "r_no_truth" / "trajectories").glob("*.png"))) == 4
    _copy_without(tmp_path / "full", tmp_path / "ekf_only", "/loc/truth/pose", "/loc/pose")
    analyze([tmp_path / "ekf_only"], tmp_path / "r_ekf")
    track = json.loads((tmp_path / "r_ekf" / "tracking.json").read_text())
    assert all(t["flown_source"] == "/gnc/ekf" and abs(t["position_error_max_m"] - np.linalg.norm(ESTIMATE_OFFSET))
               < 1e-3 for t in track)


def test_statuses_go_to_the_leg_that_names_their_goal_whenever_they_arrive(tmp_path):
    """Under load the recorder can take a plan's status after its leg has ended: the leg_end names its plan
    goals, so the status still counts for its leg, and a status of a goal no leg names does not count for
    the leg it arrived in. A bag without the names is labelled by arrival, and then the late status is lost."""
    late = {("T3", "cold"), ("T2", "warm")}
    write_bag(tmp_path / "on_time")
    write_bag(tmp_path / "late", name_plans=True, late=late)
    write_bag(tmp_path / "late_unnamed", late=late)
    on_time = analyze([tmp_path / "on_time"], tmp_path / "r0")
    named = analyze([tmp_path / "late"], tmp_path / "r1")
    assert named["table1"] == on_time["table1"] and named["labelled_plans"] == 8
    assert named["plans"] == on_time["plans"] + len(PLANS)  # the stale statuses are read, not labelled
    unnamed = analyze([tmp_path / "late_unnamed"], tmp_path / "r2")
    assert unnamed["labelled_plans"] == 6 and unnamed["table1"]["Obs_Seen|cold"]["n"] == 1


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
