"""Messages <-> ROS-free objects for the planner node and the choreographer_sim nodes.

This is the only module besides the nodes that touches ROS message types; the core never sees
them. Wire conventions (see README, "Topics"):

* A plan request / motion goal is a ``nav_msgs/Path``: ``header.stamp`` names the goal,
  ``header.frame_id`` is the reference frame, ``poses`` are the states to visit.
* A segment is a ``trajectory_msgs/MultiDOFJointTrajectory`` with one joint ``body``; each point
  carries ``transforms[0]`` = pose (world), ``velocities[0]`` = (linear velocity in world,
  angular velocity in body), ``accelerations[0]`` = (linear acceleration in world, angular
  acceleration in body), ``time_from_start`` from the segment start. That is ff_msgs/ControlState.
* Status, feedback and results are ``diagnostic_msgs/DiagnosticStatus`` with key/value pairs.
* Zones are ``visualization_msgs/MarkerArray`` CUBE markers, axis-aligned (identity orientation),
  ``pose.position`` = centre, ``scale`` = size, ``text`` = name; namespace ``keepin`` / ``keepout``
  (Astrobee's static zones: the keep-in union and keep-out boxes), ``obstacle`` (virtual obstacles,
  the choreographer's ``keepout_boxes``) and ``hazard`` (hazards reported on ``mob/mapper/hazard``).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseStamped, Transform, Twist, Vector3
from nav_msgs.msg import Path
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import Box
from planner_scp.core.segment import Segment
from planner_scp.ros.interface import GoalId, format_value
from planner_scp.ros.requests import PlanRequest, PoseIn, Zones

JOINT_NAME = "body"
NS_KEEPIN = "keepin"
NS_KEEPOUT = "keepout"
NS_OBSTACLE = "obstacle"
NS_HAZARD = "hazard"
ZONE_NAMESPACES = (NS_KEEPIN, NS_KEEPOUT, NS_OBSTACLE, NS_HAZARD)


# ----------------------------------------------------------------------------- time


def stamp_to_ns(stamp: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """builtin_interfaces/Time of nanoseconds."""
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds_to_duration(seconds: float) -> Duration:
    """builtin_interfaces/Duration of seconds (rounded to ns)."""
    ns = round(float(seconds) * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_to_seconds(d: Duration) -> float:
    """Seconds of a builtin_interfaces/Duration."""
    return float(d.sec) + float(d.nanosec) * 1e-9


def goal_id_of(stamp: Time) -> GoalId:
    """The goal id a header stamp names."""
    return GoalId(int(stamp.sec), int(stamp.nanosec))


def goal_stamp(goal_id: GoalId) -> Time:
    """The header stamp of a goal id."""
    return Time(sec=goal_id.sec, nanosec=goal_id.nanosec)


# ----------------------------------------------------------------------------- poses and paths


def pose_msg(position: Sequence[float], orientation: Sequence[float]) -> Pose:
    """geometry_msgs/Pose of a position and a scalar-last quaternion."""
    p = Pose()
    _set_pose(p, position, orientation)
    return p


def pose_arrays(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), orientation (4,) scalar-last) of a geometry_msgs/Pose."""
    return (np.array([pose.position.x, pose.position.y, pose.position.z]),
            np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]))


def path_to_request(msg: Path) -> PlanRequest:
    """The plan request a Path carries (not validated: see node_logic.check_request)."""
    poses = []
    for ps in msg.poses:
        p, q = pose_arrays(ps.pose)
        poses.append(PoseIn(tuple(p.tolist()), tuple(q.tolist()), ps.header.frame_id))
    return PlanRequest(goal_id=goal_id_of(msg.header.stamp), frame_id=msg.header.frame_id, poses=tuple(poses))


def make_path(poses: Iterable[tuple[Sequence[float], Sequence[float]]], stamp: Time, frame_id: str = "world",
              times_ns: Sequence[int] | None = None) -> Path:
    """A Path of (position, orientation) pairs; pose stamps are ``times_ns`` or the path stamp."""
    msg = Path()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    out = []
    for i, (p, q) in enumerate(poses):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = ns_to_stamp(times_ns[i]) if times_ns is not None else stamp
        _set_pose(ps.pose, p, q)
        out.append(ps)
    msg.poses = out
    return msg


def _set_pose(pose: Pose, p: Sequence[float], q: Sequence[float]) -> None:
    # attribute assignment on the default sub-messages is faster than keyword construction
    pos, ori = pose.position, pose.orientation
    pos.x, pos.y, pos.z = float(p[0]), float(p[1]), float(p[2])
    ori.x, ori.y, ori.z, ori.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])


def states_to_path(x: np.ndarray, t: np.ndarray, stamp: Time, frame_id: str = "world") -> Path:
    """The poses of a state trajectory (N+1, 13), stamped ``stamp + t_k`` (the initial-guess topic)."""
    t0 = stamp_to_ns(stamp)
    rows = np.asarray(x, dtype=float).tolist()
    return make_path(((row[0:3], row[6:10]) for row in rows), stamp, frame_id,
                     [t0 + round(tk * 1e9) for tk in np.asarray(t, dtype=float).tolist()])


def segment_to_path(segment: Segment, stamp: Time, frame_id: str = "world", start_ns: int | None = None) -> Path:
    """The poses of a segment, stamped ``start + t_k`` (mob/choreographer/segment)."""
    t0 = stamp_to_ns(stamp) if start_ns is None else int(start_ns)
    return make_path(zip(segment.position, segment.orientation, strict=True), stamp, frame_id,
                     [t0 + round(float(tk) * 1e9) for tk in segment.t])


# ----------------------------------------------------------------------------- segments


def _vec(v: Sequence[float]) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def segment_to_msg(segment: Segment, stamp: Time, frame_id: str = "world") -> MultiDOFJointTrajectory:
    """The segment as a MultiDOFJointTrajectory (one joint ``body``)."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.joint_names = [JOINT_NAME]
    # plain Python floats and attribute assignment: message construction dominates the node's own cost
    cols = [np.asarray(a, dtype=float).tolist() for a in (segment.position, segment.orientation, segment.velocity,
                                                          segment.omega, segment.accel, segment.alpha)]
    points = []
    for k, tk in enumerate(np.asarray(segment.t, dtype=float).tolist()):
        p, q, v, w, a, al = (c[k] for c in cols)
        tr = Transform()
        o = tr.translation
        o.x, o.y, o.z = p
        o = tr.rotation
        o.x, o.y, o.z, o.w = q
        vel = Twist()
        o = vel.linear
        o.x, o.y, o.z = v
        o = vel.angular
        o.x, o.y, o.z = w
        acc = Twist()
        o = acc.linear
        o.x, o.y, o.z = a
        o = acc.angular
        o.x, o.y, o.z = al
        pt = MultiDOFJointTrajectoryPoint()
        pt.transforms = [tr]
        pt.velocities = [vel]
        pt.accelerations = [acc]
        ns = round(tk * 1e9)
        pt.time_from_start.sec, pt.time_from_start.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        points.append(pt)
    msg.points = points
    return msg


_POINT_ALIGNED = struct.Struct("<I4x7dI4x6dI4x6diI")  # a point that starts 8-byte aligned: 184 bytes
_POINT_SHIFTED = struct.Struct("<I7dI4x6dI4x6diI")  # a point that starts at 4 mod 8: 180 bytes


def segment_to_cdr(segment: Segment, stamp: Time, frame_id: str = "world") -> bytes:
    """The CDR bytes of :func:`segment_to_msg`'s message, built directly (for ``publish(bytes)``).

    Python message construction plus rclpy's conversion are slow for segments of hundreds of points;
    this packs the same little-endian CDR (XCDR1, encapsulation CDR_LE) with ``struct``. The tests check
    it against ``rclpy.serialization``: same length, and it deserializes to :func:`segment_to_msg`'s
    message (only padding bytes differ: Fast CDR leaves them uninitialised, here they are zero).
    """
    buf = bytearray(b"\x00\x01\x00\x00")  # encapsulation; alignment counts from the byte after it

    def u32(v: int) -> None:
        buf.extend(b"\x00" * ((-(len(buf) - 4)) % 4))
        buf.extend(struct.pack("<I", v))

    def string(text: str) -> None:
        data = text.encode() + b"\x00"
        u32(len(data))
        buf.extend(data)

    u32(int(stamp.sec) & 0xFFFFFFFF)  # int32 sec, same bytes
    u32(int(stamp.nanosec))
    string(frame_id)
    u32(1)
    string(JOINT_NAME)
    u32(len(segment))
    rows = np.hstack([np.asarray(a, dtype=float) for a in (segment.position, segment.orientation, segment.velocity,
                                                            segment.omega, segment.accel, segment.alpha)]).tolist()
    for k, tk in enumerate(np.asarray(segment.t, dtype=float).tolist()):
        ns = round(tk * 1e9)
        offset = len(buf) - 4
        packer = _POINT_ALIGNED if offset % 8 == 0 else _POINT_SHIFTED
        buf.extend(b"\x00" * ((-offset) % 4))
        r = rows[k]
        buf.extend(packer.pack(1, *r[0:7], 1, *r[7:13], 1, *r[13:19], ns // 1_000_000_000, ns % 1_000_000_000))
    return bytes(buf)


def cdr_to_segment(data: bytes) -> tuple[Segment, Time, str]:
    """(segment, header stamp, frame_id) from the CDR bytes of a MultiDOFJointTrajectory (``raw=True``
    subscriptions): the inverse of :func:`segment_to_cdr`, much faster than rclpy's deserialization.

    Raises ValueError when the bytes are not little-endian CDR or a point does not have exactly
    one transform (velocities / accelerations may be absent: zeros, as in :func:`msg_to_segment`).
    """
    mv = memoryview(data)
    if len(mv) < 4 or bytes(mv[0:2]) != b"\x00\x01":
        raise ValueError("not little-endian CDR (encapsulation must be 0x0001)")
    pos = 4

    def align(n: int) -> None:
        nonlocal pos
        pos += (-(pos - 4)) % n

    def u32() -> int:
        nonlocal pos
        align(4)
        (v,) = struct.unpack_from("<I", mv, pos)
        pos += 4
        return v

    def string() -> str:
        nonlocal pos
        n = u32()
        text = bytes(mv[pos:pos + n - 1]).decode()
        pos += n
        return text

    def doubles(n: int) -> tuple[float, ...]:
        nonlocal pos
        align(8)
        v = struct.unpack_from(f"<{n}d", mv, pos)
        pos += 8 * n
        return v

    try:
        sec = struct.unpack_from("<i", mv, pos)[0]
        pos += 4
        nanosec = u32()
        frame_id = string()
        for _ in range(u32()):
            string()
        k = u32()
        t = np.zeros(k)
        rows = np.zeros((k, 19))
        for i in range(k):
            n_tr = u32()
            if n_tr != 1:
                raise ValueError(f"point {i} has {n_tr} transforms, expected 1 (joint '{JOINT_NAME}')")
            rows[i, 0:7] = doubles(7)
            for col in (7, 13):
                n = u32()
                for j in range(n):
                    v = doubles(6)
                    if j == 0:
                        rows[i, col:col + 6] = v
            align(4)
            d_sec, d_nsec = struct.unpack_from("<iI", mv, pos)
            pos += 8
            t[i] = d_sec + d_nsec * 1e-9
    except struct.error as exc:
        raise ValueError(f"truncated MultiDOFJointTrajectory: {exc}") from None
    seg = Segment(t=t, position=rows[:, 0:3], orientation=rows[:, 3:7], velocity=rows[:, 7:10], omega=rows[:, 10:13],
                  accel=rows[:, 13:16], alpha=rows[:, 16:19])
    return seg, Time(sec=sec, nanosec=nanosec), frame_id


def msg_to_segment(msg: MultiDOFJointTrajectory) -> Segment:
    """The segment a MultiDOFJointTrajectory carries; raises ValueError when it is not one joint per point."""
    k = len(msg.points)
    t = np.zeros(k)
    arrays = {name: np.zeros((k, 4 if name == "orientation" else 3)) for name in
              ("position", "orientation", "velocity", "omega", "accel", "alpha")}
    for i, pt in enumerate(msg.points):
        if len(pt.transforms) != 1:
            raise ValueError(f"point {i} has {len(pt.transforms)} transforms, expected 1 (joint '{JOINT_NAME}')")
        tr = pt.transforms[0]
        t[i] = duration_to_seconds(pt.time_from_start)
        arrays["position"][i] = (tr.translation.x, tr.translation.y, tr.translation.z)
        arrays["orientation"][i] = (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w)
        if pt.velocities:
            v = pt.velocities[0]
            arrays["velocity"][i] = (v.linear.x, v.linear.y, v.linear.z)
            arrays["omega"][i] = (v.angular.x, v.angular.y, v.angular.z)
        if pt.accelerations:
            a = pt.accelerations[0]
            arrays["accel"][i] = (a.linear.x, a.linear.y, a.linear.z)
            arrays["alpha"][i] = (a.angular.x, a.angular.y, a.angular.z)
    return Segment(t=t, **arrays)


# ----------------------------------------------------------------------------- diagnostics


def make_status(name: str, level: int, message: str, values: Mapping[str, Any] | Iterable[tuple[str, Any]],
                hardware_id: str = "") -> DiagnosticStatus:
    """A DiagnosticStatus with key/value pairs (values formatted by node_logic.format_value)."""
    msg = DiagnosticStatus()
    msg.level = bytes([int(level)])
    msg.name = name
    msg.message = message
    msg.hardware_id = hardware_id
    items = values.items() if isinstance(values, Mapping) else values
    msg.values = [KeyValue(key=str(k), value=format_value(v)) for k, v in items]
    return msg


def status_values(msg: DiagnosticStatus) -> dict[str, str]:
    """The key/value pairs of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in msg.values}


def status_level(msg: DiagnosticStatus) -> int:
    """The level of a DiagnosticStatus as an int (rclpy gives bytes)."""
    level = msg.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def header(stamp: Time, frame_id: str = "") -> Header:
    """std_msgs/Header (the cancel message)."""
    return Header(stamp=stamp, frame_id=frame_id)


# ----------------------------------------------------------------------------- zones


def zones_to_markers(keep_in: Sequence[Box], keep_out: Sequence[Box], stamp: Time,
                     frame_id: str = "world", obstacles: Sequence[Box] = (), hazards: Sequence[Box] = (),
                     names: Mapping[str, Sequence[str]] | None = None) -> MarkerArray:
    """Zones as CUBE markers (namespaces ``keepin``, ``keepout``, ``obstacle``, ``hazard``; ``text`` = the
    zone's name from ``names[namespace]``); the first marker is a DELETEALL so a new array replaces the old one."""
    arr = MarkerArray()
    clear = Marker()
    clear.header.stamp = stamp
    clear.header.frame_id = frame_id
    clear.action = Marker.DELETEALL
    arr.markers.append(clear)
    names = names or {}
    for ns, boxes, rgba in ((NS_KEEPIN, keep_in, (0.0, 1.0, 0.0, 0.1)), (NS_KEEPOUT, keep_out, (1.0, 0.0, 0.0, 0.5)),
                            (NS_OBSTACLE, obstacles, (1.0, 0.5, 0.0, 0.6)), (NS_HAZARD, hazards, (1.0, 0.0, 1.0, 0.8))):
        labels = list(names.get(ns, ()))
        for i, box in enumerate(boxes):
            m = Marker()
            m.header.stamp = stamp
            m.header.frame_id = frame_id
            m.ns = ns
            m.id = i
            m.type = Marker.CUBE
            m.action = Marker.ADD
            m.pose = pose_msg(box.center, (0.0, 0.0, 0.0, 1.0))
            m.scale = _vec(box.size)
            m.color.r, m.color.g, m.color.b, m.color.a = rgba
            m.text = labels[i] if i < len(labels) else f"{ns}_{i}"
            arr.markers.append(m)
    return arr


class ZoneTable:
    """Applies MarkerArray updates (ADD / DELETE / DELETEALL) and yields the current :class:`Zones`."""

    def __init__(self, frame_id: str = "world") -> None:
        self.frame_id = frame_id
        self._boxes: dict[tuple[str, int], tuple[Box, str]] = {}
        self.received = False
        self.warnings: list[str] = []

    def apply(self, arr: MarkerArray) -> Zones:
        """Apply one MarkerArray; invalid markers are skipped and listed in ``warnings``."""
        self.received = True
        self.warnings = []
        for m in arr.markers:
            if m.action == Marker.DELETEALL:
                self._boxes.clear()
                continue
            key = (m.ns, int(m.id))
            if m.action == Marker.DELETE:
                self._boxes.pop(key, None)
                continue
            if m.ns not in ZONE_NAMESPACES:
                continue
            if m.type != Marker.CUBE:
                self.warnings.append(f"zone marker {m.ns}/{m.id} ignored: type {m.type} is not CUBE")
                continue
            if m.header.frame_id not in ("", self.frame_id):
                self.warnings.append(f"zone marker {m.ns}/{m.id} ignored: frame '{m.header.frame_id}'")
                continue
            q = m.pose.orientation
            if abs(abs(q.w) - 1.0) > 1e-6 and not (q.x == q.y == q.z == q.w == 0.0):
                self.warnings.append(f"zone marker {m.ns}/{m.id} ignored: rotated boxes are not supported")
                continue
            c = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
            s = np.array([m.scale.x, m.scale.y, m.scale.z])
            try:
                self._boxes[key] = (Box.from_corners(c - s / 2, c + s / 2, f"{m.ns}[{m.id}]"), m.text or f"{m.ns}_{m.id}")
            except ProblemError as exc:
                self.warnings.append(f"zone marker {m.ns}/{m.id} ignored: {exc}")
        return self.zones

    @property
    def zones(self) -> Zones:
        """The zones as the markers received so far define them."""
        keys = sorted(self._boxes)
        ins = [self._boxes[k] for k in keys if k[0] == NS_KEEPIN]
        outs = [self._boxes[k] for k in keys if k[0] == NS_KEEPOUT]
        obs = [self._boxes[k] for k in keys if k[0] in (NS_OBSTACLE, NS_HAZARD)]
        return Zones(keep_in=tuple(b for b, _ in ins), keep_out=tuple(b for b, _ in outs),
                     obstacles=tuple(b for b, _ in obs), keep_out_names=tuple(n for _, n in outs),
                     obstacle_names=tuple(n for _, n in obs))
