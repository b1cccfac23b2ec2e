"""The recorder node: every topic of the ROS graph into one rosbag2/MCAP bag per run.

It discovers topics continuously (every ``discovery_period_s``) and subscribes to each one as soon
as it has a publisher, with the publishers' QoS (transient local when they all are, so latched
topics such as the planner registration and the zones are captured even when they were published
before the subscription; best effort when any publisher is). Messages are taken serialized
(``raw=True``) and written as they arrive, stamped with the receive time (log time) and the
publisher's source time (publish time), like ``ros2 bag record``. /rosout and /parameter_events
are topics like any other, so logs and every parameter change are in the bag.

Message definitions come from the rosbags type store for ROS 2 Kilted (standard messages), or
from the ``.msg`` files installed with the message packages; the type hash is the one the
publishers announce (RIHS01), so ``ros2 bag info`` and rosbags' AnyReader both read the bag.

Crash safety is the bag writer's: see :mod:`choreographer_sim.bag`. ``python -m
choreographer_sim.ros.recorder repair <bag>`` fixes a bag torn by a kill during a flush.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from choreographer_sim.bag import BagWriter
from choreographer_sim.bag import main as bag_main

_TYPESTORE = None
_TYPESTORE_LOCK = threading.Lock()


def _typestore():
    global _TYPESTORE
    with _TYPESTORE_LOCK:
        if _TYPESTORE is None:
            from rosbags.typesys import Stores, get_typestore

            _TYPESTORE = get_typestore(Stores.ROS2_KILTED)
        return _TYPESTORE


def _share_dirs() -> list[Path]:
    dirs = [Path(sys.prefix) / "share"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    return dirs


def message_definition(msgtype: str) -> str:
    """The ros2msg definition text of ``msgtype`` (``pkg/msg/Name``) with its dependencies.

    Raises KeyError when neither the type store nor an installed .msg file knows the type.
    """
    store = _typestore()
    with _TYPESTORE_LOCK:
        if msgtype not in store.fielddefs:
            from rosbags.typesys import get_types_from_msg

            pkg, _, name = msgtype.split("/")
            for share in _share_dirs():
                path = share / pkg / "msg" / f"{name}.msg"
                if path.is_file():
                    store.register(get_types_from_msg(path.read_text(), msgtype))
                    break
            else:
                raise KeyError(f"no message definition for {msgtype}")
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        return text


def get_message(msgtype: str) -> type:
    """The Python class of ``pkg/msg/Name``."""
    import importlib

    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def qos_dict(qos: Any) -> dict[str, Any]:
    """A publisher QoS in rosbag2 metadata v9 form."""

    def dur(d: Any) -> dict[str, int]:
        ns = int(d.nanoseconds)
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    return {"history": qos.history.name.lower(), "depth": int(qos.depth),
            "reliability": qos.reliability.name.lower(), "durability": qos.durability.name.lower(),
            "deadline": dur(qos.deadline), "lifespan": dur(qos.lifespan),
            "liveliness": qos.liveliness.name.lower(),
            "liveliness_lease_duration": dur(qos.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}


class RecorderNode(Node):
    """Records every topic into ``<bag_root>/<run_id>/`` (see the module docstring)."""

    def __init__(self, bag_root: str | Path = "bags", run_id: str = "", *, context: Any = None,
                 flush_period_s: float = 1.0, discovery_period_s: float = 0.1,
                 exclude: Sequence[str] = (), node_name: str = "recorder") -> None:
        super().__init__(node_name, context=context)
        self.writer = BagWriter(Path(bag_root), run_id, custom_data={"recorder": "choreographer_sim"})
        self.exclude = set(exclude)
        self._subs: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._lock = threading.Lock()
        self._last_message = time.monotonic()
        self.create_timer(discovery_period_s, self._discover)
        self.create_timer(flush_period_s, self.writer.flush)
        self._discover()
        self.get_logger().info(f"recording to {self.writer.path}")

    @property
    def bag_path(self) -> Path:
        """The bag directory of this run."""
        return self.writer.path

    def recording(self, topic: str) -> bool:
        """Whether ``topic`` (absolute name) is subscribed and matched with every publisher it has."""
        with self._lock:
            sub = self._subs.get(topic)
        if sub is None:
            return False
        matched = sub.get_publisher_count()
        return matched > 0 and matched >= len(self.get_publishers_info_by_topic(topic))

    def caught_up(self) -> list[str]:
        """Topics that have publishers but are not (fully) recorded yet; empty when the recorder is caught up."""
        missing = []
        for name, types in self.get_topic_names_and_types():
            if name in self.exclude or name in self._skipped or not types:
                continue
            if self.count_publishers(name) > 0 and not self.recording(name):
                missing.append(name)
        return missing

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or name in self._skipped or name in self.exclude or not types:
                continue
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue  # subscribe once someone publishes, with their QoS
            self._subscribe(name, types[0], infos)

    def _subscribe(self, name: str, msgtype: str, infos: list) -> None:
        try:
            msgdef = message_definition(msgtype)
            msg_class = get_message(msgtype)
        except (KeyError, AttributeError, ModuleNotFoundError, ValueError) as exc:
            self._skipped.add(name)
            self.get_logger().warning(f"not recording {name} ({msgtype}): {exc}")
            return
        qos_list = [qos_dict(i.qos_profile) for i in infos]
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        type_hash = str(infos[0].topic_type_hash)
        if not type_hash.startswith("RIHS01_"):
            type_hash = _typestore().hash_rihs01(msgtype)
        self.writer.add_topic(name, msgtype, msgdef, type_hash, qos_list)

        sub = self.create_subscription(msg_class, name, self._make_callback(name), qos, raw=True)
        with self._lock:
            self._subs[name] = sub

    def quiet(self, quiet_s: float = 0.3) -> bool:
        """Whether no message has arrived for ``quiet_s`` (what is queued has been written)."""
        return time.monotonic() - self._last_message > quiet_s

    def wait_quiet(self, quiet_s: float = 0.3, timeout_s: float = 5.0) -> bool:
        """Block until no message has arrived for ``quiet_s`` (the queues are drained); False on timeout.

        Call it after the publishers stopped and before shutdown, so the last messages of a run (the
        final result, the last telemetry) reach the bag instead of dying in a subscription queue.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if time.monotonic() - self._last_message > quiet_s:
                return True
            time.sleep(0.02)
        return False

    def _make_callback(self, topic: str):
        writer = self.writer

        def on_message(data: bytes, info: Any) -> None:  # two arguments: rclpy passes the MessageInfo
            self._last_message = time.monotonic()
            now = time.time_ns()
            pub = int(info.get("source_timestamp", 0) or 0) if info else 0
            seq = int(info.get("publication_sequence_number", 0) or 0) if info else 0
            writer.write(topic, data, now, pub or now, seq)

        return on_message

    def destroy_node(self) -> None:
        """Close the bag (final MCAP summary and metadata), then destroy the node."""
        self.writer.close()
        super().destroy_node()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m choreographer_sim.ros.recorder repair <bag_dir>`` (same as ``python -m choreographer_sim.bag``)."""
    return bag_main(argv)


if __name__ == "__main__":
    sys.exit(main())
