"""Read one or more rosbag2/MCAP bags of mission runs into plain Python records.

Only the bags are read (rosbags' AnyReader), never any planner memory. Plans are labelled with
their mission leg (``/mission/event`` leg_start/leg_end events carry trajectory id, category,
cold/warm mode and leg index): by the plan goal ids the leg_end names, else (older bags) by the
leg active when the recorder took the status. A corrupt or truncated bag
raises :class:`BagError` naming the file and saying how much was read before the damage.

Two time bases live in a bag and are never mixed: *log time* (when the recorder received a
message) orders the mission events, plan statuses and motion results; the *header stamps* of the
simulator's messages (sim time) time the flight. A leg's flight is the window
``[control_start_stamp, control_end_stamp]`` of its motion result (sim time), its reference the
segments the controller flew (``/gnc/ctl/segment``, stamped with their start) and its flown path
the poses stamped inside that window: ``/loc/truth/pose`` when the bag has it, else the estimate
``/loc/pose``, else ``/gnc/ekf`` (a real robot's bag has no truth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner_scp.core.segment import Segment

PLAN_STATUS = "/mob/planner_scp/plan/status"
PLAN_GUESS = "/mob/planner_scp/plan/initial_guess"
PLAN_RESULT = "/mob/planner_scp/plan/result"
TRUTH = "/loc/truth/pose"
LOC_POSE = "/loc/pose"
EKF = "/gnc/ekf"
#: where the flown path comes from, best first
FLOWN_SOURCES = (TRUTH, LOC_POSE, EKF)
CTL_SEGMENT = "/gnc/ctl/segment"
MISSION = "/mission/event"
MOTION_RESULT = "/mob/motion/result"


class BagError(RuntimeError):
    """A bag could not be read (fully); ``path`` names it, ``messages_read`` says how far it got."""

    def __init__(self, path: Path, reason: str, messages_read: int = 0):
        self.path, self.reason, self.messages_read = Path(path), reason, messages_read
        super().__init__(f"{path}: {reason} (read {messages_read} messages before the error)")


def _num(text: str) -> float | int | str:
    try:
        value = int(text)
        return value
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


_TEXT_KEYS = {"goal_id", "trajectory", "category", "mode", "event", "initial_guess", "plan_status", "reason",
              "motion_goal_id", "plan_goal_id", "plan_goal_ids", "control_start_stamp", "control_end_stamp"}


def _values(msg) -> dict[str, object]:
    """Key/values with numbers parsed, except identifiers and labels, which stay text."""
    return {kv.key: kv.value if kv.key in _TEXT_KEYS else _num(kv.value) for kv in msg.values}


def _stamp(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


@dataclass
class StatusRecord:
    """One result (a DiagnosticStatus): log time, bag, goal id, response code, message, key/values."""

    time_s: float
    bag: str
    goal_id: str
    response: int
    message: str
    values: dict[str, object]


@dataclass
class PlanRecord(StatusRecord):
    trajectory: str = ""
    category: str = ""
    mode: str = ""
    leg: int = -1

    def get(self, key: str, default: float = math.nan) -> float:
        v = self.values.get(key, default)
        return float(v) if isinstance(v, (int, float)) else default


@dataclass
class LegRecord:
    bag: str
    trajectory: str
    category: str
    mode: str
    leg: int
    start_s: float
    end_s: float = math.nan
    motion_response: int | None = None
    aborted: bool = False
    reason: str = ""
    values: dict[str, object] = field(default_factory=dict)


def stamp_seconds(text: object) -> float:
    """A ``sec.nanosec`` stamp (as the nodes write them) in seconds; NaN when absent or malformed."""
    sec, _, nsec = str(text).partition(".")
    try:
        return int(sec) + int(nsec.ljust(9, "0")[:9]) * 1e-9
    except ValueError:
        return math.nan


@dataclass
class MotionRecord(StatusRecord):
    """One ``/mob/motion/result``."""

    @property
    def control_window(self) -> tuple[float, float]:
        """(start, end) of the flight, sim-time stamps in seconds (NaN when nothing was flown)."""
        return (stamp_seconds(self.values.get("control_start_stamp", "")),
                stamp_seconds(self.values.get("control_end_stamp", "")))


@dataclass
class PathArrays:
    t: np.ndarray  # bag time for recorded streams, time from start for planned ones
    position: np.ndarray
    orientation: np.ndarray
    stamp: np.ndarray | None = None  # header stamps (simulation time) of recorded streams


@dataclass
class FlightLog:
    bags: list[str] = field(default_factory=list)
    plans: list[PlanRecord] = field(default_factory=list)
    legs: list[LegRecord] = field(default_factory=list)
    guesses: dict[str, PathArrays] = field(default_factory=dict)  # key: bag|goal_id
    results: dict[str, PathArrays] = field(default_factory=dict)
    result_segments: dict[str, Segment] = field(default_factory=dict)  # key: bag|goal_id
    motions: dict[str, MotionRecord] = field(default_factory=dict)  # key: bag|goal_id
    #: per bag, the flown path (t = header stamps, sim time) from the best source the bag has
    flown: dict[str, PathArrays] = field(default_factory=dict)
    flown_source: dict[str, str] = field(default_factory=dict)
    #: per bag, the segments the controller flew: (start stamp in s, segment), by start
    control_segments: dict[str, list[tuple[float, Segment]]] = field(default_factory=dict)
    events: list[tuple[float, str, dict]] = field(default_factory=list)
    topic_counts: dict[str, int] = field(default_factory=dict)

    def labelled_plans(self) -> list[PlanRecord]:
        return [p for p in self.plans if p.trajectory]


def _path_arrays(msg, stamp0: float | None = None) -> PathArrays:
    poses = msg.poses
    t = np.array([_stamp(p.header) for p in poses]) if poses else np.zeros(0)
    pos = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in poses]).reshape(-1, 3)
    quat = np.array([[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w]
                     for p in poses]).reshape(-1, 4)
    if stamp0 is not None and t.size:
        t = t - stamp0
    return PathArrays(t, pos, quat)


def _segment(msg) -> Segment:
    """A MultiDOFJointTrajectory (rosbags) as a core Segment (missing velocities/accelerations: zero)."""
    pts = msg.points
    k = len(pts)
    rows = np.zeros((k, 19))
    t = np.zeros(k)
    for i, p in enumerate(pts):
        tr = p.transforms[0]
        rows[i, 0:7] = (tr.translation.x, tr.translation.y, tr.translation.z, tr.rotation.x, tr.rotation.y,
                        tr.rotation.z, tr.rotation.w)
        for col, items in ((7, p.velocities), (13, p.accelerations)):
            if items:
                v = items[0]
                rows[i, col:col + 6] = (v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z)
        t[i] = p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
    return Segment(t=t, position=rows[:, 0:3], orientation=rows[:, 3:7], velocity=rows[:, 7:10],
                   omega=rows[:, 10:13], accel=rows[:, 13:16], alpha=rows[:, 16:19])


def _pose_of(topic: str, msg) -> tuple[float, list[float], list[float]]:
    """(header stamp s, position, quaternion) of a PoseStamped or an Odometry."""
    pose = msg.pose.pose if topic == EKF else msg.pose
    p, q = pose.position, pose.orientation
    return _stamp(msg.header), [p.x, p.y, p.z], [q.x, q.y, q.z, q.w]


def _trajectory_arrays(msg) -> PathArrays:
    pts = msg.points
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
    pos = np.array([[p.transforms[0].translation.x, p.transforms[0].translation.y, p.transforms[0].translation.z]
                    for p in pts]).reshape(-1, 3)
    quat = np.array([[p.transforms[0].rotation.x, p.transforms[0].rotation.y, p.transforms[0].rotation.z,
                      p.transforms[0].rotation.w] for p in pts]).reshape(-1, 4)
    return PathArrays(t, pos, quat)


def read_bags(paths: list[str | Path]) -> FlightLog:
    """All mission-relevant content of the bags, in bag-time order per bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    log = FlightLog()
    store = get_typestore(Stores.ROS2_KILTED)
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise BagError(path, "no such bag")
        count = 0
        poses: dict[str, tuple[list, list, list, list]] = {t: ([], [], [], []) for t in FLOWN_SOURCES}
        segments: dict[float, Segment] = {}
        open_legs: dict[tuple[str, str, int], LegRecord] = {}
        current: LegRecord | None = None
        try:
            with AnyReader([path], default_typestore=store) as reader:
                wanted = {PLAN_STATUS, PLAN_GUESS, PLAN_RESULT, MISSION, MOTION_RESULT, CTL_SEGMENT}
                present = {c.topic for c in reader.connections if c.msgcount}
                source = next((t for t in FLOWN_SOURCES if t in present), None)
                if source is not None:
                    wanted.add(source)
                conns = [c for c in reader.connections if c.topic in wanted]
                for c in reader.connections:
                    log.topic_counts[c.topic] = log.topic_counts.get(c.topic, 0) + c.msgcount
                for conn, stamp_ns, data in reader.messages(connections=conns):
                    msg = reader.deserialize(data, conn.msgtype)
                    count += 1
                    t = stamp_ns * 1e-9
                    key = str(path)
                    if conn.topic == MISSION:
                        vals = _values(msg)
                        log.events.append((t, str(vals.get("event", "")), vals))
                        event = vals.get("event")
                        if event == "leg_start":
                            current = LegRecord(key, str(vals.get("trajectory", "")), str(vals.get("category", "")),
                                                str(vals.get("mode", "")), int(vals.get("leg", -1)), t)
                            open_legs[(current.trajectory, current.mode, current.leg)] = current
                            log.legs.append(current)
                        elif event in ("leg_end", "abort") and current is not None:
                            current.end_s = t
                            current.values.update(vals)
                            if isinstance(vals.get("motion_response"), int):
                                current.motion_response = int(vals["motion_response"])
                            if event == "abort":
                                current.aborted = True
                                current.reason = str(vals.get("reason", msg.message))
                            if event == "leg_end":
                                current = None
                    elif conn.topic == PLAN_STATUS:
                        vals = _values(msg)
                        rec = PlanRecord(t, key, str(vals.get("goal_id", "")), int(vals.get("response", 0)),
                                         msg.message, vals)
                        if current is not None:
                            rec.trajectory, rec.category, rec.mode, rec.leg = (current.trajectory, current.category,
                                                                               current.mode, current.leg)
                        log.plans.append(rec)
                    elif conn.topic == PLAN_GUESS:
                        arr = _path_arrays(msg)
                        if arr.t.size:
                            arr.t = arr.t - arr.t[0]
                        log.guesses[f"{key}|{_goal_key(msg.header)}"] = arr
                    elif conn.topic == PLAN_RESULT:
                        log.results[f"{key}|{_goal_key(msg.header)}"] = _trajectory_arrays(msg)
                        if msg.points:
                            log.result_segments[f"{key}|{_goal_key(msg.header)}"] = _segment(msg)
                    elif conn.topic == MOTION_RESULT:
                        vals = _values(msg)
                        gid = str(vals.get("goal_id", ""))
                        log.motions[f"{key}|{gid}"] = MotionRecord(t, key, gid, int(vals.get("response", 0)),
                                                                   msg.message, vals)
                    elif conn.topic == CTL_SEGMENT:
                        if msg.points:
                            segments[_stamp(msg.header)] = _segment(msg)
                    elif conn.topic in FLOWN_SOURCES:
                        stamp, p, q = _pose_of(conn.topic, msg)
                        arrays = poses[conn.topic]
                        arrays[0].append(t)
                        arrays[1].append(stamp)
                        arrays[2].append(p)
                        arrays[3].append(q)
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 - any reader failure becomes a clear, file-named error
            raise BagError(path, f"corrupt or truncated bag: {type(exc).__name__}: {exc}", count) from None
        log.bags.append(str(path))
        _label_named_plans([p for p in log.plans if p.bag == str(path)], [lg for lg in log.legs if lg.bag == str(path)])
        for topic in FLOWN_SOURCES:
            log_t, stamps, pos, quat = poses[topic]
            if log_t:
                order = np.argsort(stamps, kind="stable")
                st = np.array(stamps)[order]
                log.flown[str(path)] = PathArrays(st, np.array(pos)[order], np.array(quat)[order], st)
                log.flown_source[str(path)] = topic
                break
        log.control_segments[str(path)] = sorted(segments.items())
    return log


def _label_named_plans(plans: list[PlanRecord], legs: list[LegRecord]) -> None:
    """Give each plan status the leg whose leg_end names its goal (``plan_goal_ids``), whenever it arrived.

    Arrival order labels the rest (a bag without the ids): the status of a plan that a leg names but that
    the recorder took after that leg's end would otherwise go unlabelled, and one taken inside the window
    of a leg that names its plans, but not this one, is not that leg's.
    """
    owner: dict[str, LegRecord] = {}
    naming: set[tuple[str, str, int]] = set()
    for leg in legs:
        ids = str(leg.values.get("plan_goal_ids", "")).split()
        if ids:
            naming.add((leg.trajectory, leg.mode, leg.leg))
        owner.update({gid: leg for gid in ids})
    for rec in plans:
        leg = owner.get(rec.goal_id)
        if leg is not None:
            rec.trajectory, rec.category, rec.mode, rec.leg = leg.trajectory, leg.category, leg.mode, leg.leg
        elif (rec.trajectory, rec.mode, rec.leg) in naming:
            rec.trajectory, rec.category, rec.mode, rec.leg = "", "", "", -1


def _goal_key(header) -> str:
    """Goal ids are the request stamp: ``sec.nanosec`` with nine digits, as the node prints them."""
    return f"{header.stamp.sec}.{header.stamp.nanosec:09d}"
