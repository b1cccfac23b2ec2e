"""rosbag2 directories with MCAP storage, written so that a killed run still leaves a readable bag.

Layout (what ``ros2 bag record -s mcap`` writes)::

    <root>/<run_id>/metadata.yaml          rosbag2 metadata, version 9
    <root>/<run_id>/<run_id>_0.mcap        MCAP, profile ros2, schemas ros2msg, messages CDR

Names carry the run id; the directory is created exclusively and the file opened with ``xb``,
so a run never overwrites another (a clash raises FileExistsError).

Crash safety. Messages are buffered in the current MCAP chunk and written out by
:meth:`BagWriter.flush` (the recorder calls it every second). Every flush also appends a
provisional *tail* - a DataEnd record and a Footer whose summary offset is 0 - and rewrites
metadata.yaml atomically. MCAP readers (rosbags, the mcap CLI, rosbag2's mcap plugin) read a file
with such a footer by scanning it, so a run killed with SIGKILL between flushes leaves a bag that
opens as it is and holds everything up to the last flush (at most one flush period lost). Between
flushes whatever the mcap Writer emits stays in memory (it emits a chunk at each flush);
each flush writes them and a new tail over the old one in a single write, and
:meth:`BagWriter.close` writes the real summary. Only a kill inside that one system call can leave
a torn tail: :func:`repair` (CLI:
``python -m choreographer_sim.ros.recorder repair <bag>``) then rewrites the file from its intact
records, like ``mcap recover``, and regenerates metadata.yaml.

ROS-free: the recorder node (choreographer_sim.ros.recorder) feeds it serialized CDR messages.
"""

from __future__ import annotations

import os
import secrets
import struct
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer

MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER = 0x02
_OP_DATA_END = 0x0F
ROS_DISTRO = "kilted"
METADATA_VERSION = 9


def new_run_id(prefix: str = "run") -> str:
    """``<prefix>_<UTC yyyymmddThhmmssZ>_<6 hex>``: sortable and unique."""
    return f"{prefix}_{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}_{secrets.token_hex(3)}"


def _provisional_tail() -> bytes:
    """DataEnd (crc 0 = not computed) + Footer (no summary: readers scan) + closing magic."""
    data_end = struct.pack("<BQI", _OP_DATA_END, 4, 0)
    footer = struct.pack("<BQQQI", _OP_FOOTER, 20, 0, 0, 0)
    return data_end + footer + MCAP_MAGIC


class _TailFile:
    """A file whose bytes reach the disk only together with a provisional tail behind them.

    The mcap Writer's bytes collect in memory; :meth:`write_tail` (every flush) writes them and a
    fresh tail in *one* write at the data's end, over the previous tail. So the file on disk is
    always the data up to the last flush plus a valid tail, except if the process dies inside that
    single system call. Deliberately not an io.RawIOBase: the mcap Writer would wrap that in a
    BufferedWriter of its own.
    """

    def __init__(self, path: Path) -> None:
        self._f = path.open("xb", buffering=0)
        self._end = 0  # bytes of data on disk, the tail excluded
        self._pending = bytearray()

    def write(self, data: Any) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._end + len(self._pending)

    def flush(self) -> None:
        """Nothing reaches the disk without a tail: see :meth:`write_tail`."""

    def _write_at_end(self, blob: bytes) -> None:
        self._f.seek(self._end)
        view = memoryview(blob)
        while view:
            view = view[self._f.write(view):]

    def write_tail(self) -> None:
        self._write_at_end(bytes(self._pending) + _provisional_tail())
        self._end += len(self._pending)
        self._pending.clear()

    def finish(self) -> None:
        self._write_at_end(bytes(self._pending))
        self._end += len(self._pending)
        self._pending.clear()
        self._f.truncate(self._end)
        os.fsync(self._f.fileno())
        self._f.close()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


@dataclass
class TopicInfo:
    """A registered topic: its type, hash, offered QoS, channel id and message count."""
    name: str
    msgtype: str
    type_hash: str
    qos: list[dict[str, Any]]
    channel_id: int = 0
    count: int = 0


@dataclass
class BagWriter:
    """A rosbag2 directory being written (see the module docstring). Thread-safe."""

    root: Path
    run_id: str = ""
    chunk_size: int = 64 * 1024 * 1024  # chunks are cut by flush(), not by size
    custom_data: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        self.run_id = self.run_id or new_run_id()
        self.path = self.root / self.run_id
        self.root.mkdir(parents=True, exist_ok=True)
        self.path.mkdir(exist_ok=False)  # never overwrite another run
        self.file_name = f"{self.run_id}_0.mcap"
        self._file = _TailFile(self.path / self.file_name)
        self._writer = Writer(self._file, chunk_size=self.chunk_size, compression=CompressionType.NONE)
        self._writer.start(profile="ros2", library="planner_scp choreographer_sim recorder")
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self.topics: dict[str, TopicInfo] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._count = 0
        self.closed = False
        self.flush()

    def add_topic(self, name: str, msgtype: str, msgdef: str, type_hash: str,
                  qos: Sequence[Mapping[str, Any]] = ()) -> TopicInfo:
        """Register a topic (once); ``msgdef`` is the ros2msg text (with its dependencies)."""
        with self._lock:
            if name in self.topics:
                return self.topics[name]
            if msgtype not in self._schemas:
                self._schemas[msgtype] = self._writer.register_schema(msgtype, "ros2msg", msgdef.encode())
            qos_list = [dict(q) for q in qos]
            metadata = {"offered_qos_profiles": yaml.safe_dump(qos_list, sort_keys=False) if qos_list else "",
                        "topic_type_hash": type_hash}
            cid = self._writer.register_channel(name, "cdr", self._schemas[msgtype], metadata)
            info = TopicInfo(name, msgtype, type_hash, qos_list, cid)
            self.topics[name] = info
            return info

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
              sequence: int = 0) -> None:
        """Buffer one serialized (CDR) message; it reaches the file at the next flush."""
        with self._lock:
            if self.closed:
                return
            info = self.topics[topic]
            self._writer.add_message(info.channel_id, int(log_time_ns), bytes(data),
                                     int(publish_time_ns if publish_time_ns else log_time_ns), int(sequence) & 0xFFFFFFFF)
            info.count += 1
            self._count += 1
            self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
            self._end_ns = max(self._end_ns, log_time_ns)

    def flush(self) -> None:
        """Write buffered messages, a provisional tail and metadata.yaml: the bag is readable now."""
        with self._lock:
            if self.closed:
                return
            self._writer.flush()
            self._file.write_tail()
            self._write_metadata(complete=False)

    def close(self) -> None:
        """Write the MCAP summary and the final metadata.yaml (idempotent)."""
        with self._lock:
            if self.closed:
                return
            self._writer.finish()
            self._file.finish()
            self.closed = True
            self._write_metadata(complete=True)

    @property
    def message_count(self) -> int:
        """Messages written so far (all topics)."""
        return self._count

    def _write_metadata(self, complete: bool) -> None:
        topics = [(t.name, t.msgtype, t.type_hash, t.qos, t.count) for t in self.topics.values()]
        meta = metadata_dict(self.file_name, topics, self._start_ns or 0, self._end_ns,
                             {**self.custom_data, "run_id": self.run_id, "complete": str(complete).lower()})
        write_metadata(self.path, meta)


def metadata_dict(file_name: str, topics: Sequence[tuple[str, str, str, list, int]], start_ns: int, end_ns: int,
                  custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """rosbag2 metadata (version 9, one MCAP file) for ``topics`` = (name, type, hash, qos list, count)."""
    count = sum(t[4] for t in topics)
    duration = max(0, end_ns - start_ns) if count else 0
    return {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start_ns if count else 0},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": qos, "type_description_hash": type_hash},
             "message_count": n}
            for name, msgtype, type_hash, qos, n in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start_ns if count else 0},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": dict(custom_data or {}),
        "ros_distro": ROS_DISTRO,
    }}


def write_metadata(bag_dir: Path, meta: Mapping[str, Any]) -> None:
    """Atomically replace ``bag_dir/metadata.yaml``."""
    tmp = Path(bag_dir) / "metadata.yaml.tmp"
    tmp.write_text(yaml.safe_dump(dict(meta), sort_keys=False))
    os.replace(tmp, Path(bag_dir) / "metadata.yaml")


# ----------------------------------------------------------------------------- repair


@dataclass
class RepairReport:
    """What :func:`repair` kept: messages per topic, and whether the file was rewritten."""
    path: Path
    messages: int
    topics: dict[str, int]
    rewritten: bool
    note: str = ""


def _iter_records(data: bytes, start: int) -> tuple[list[tuple[int, bytes]], int]:
    """Top-level (opcode, body) records from ``start`` until the first incomplete one; (records, end)."""
    out = []
    pos = start
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0 or pos + 9 + length > len(data):
            break
        out.append((op, data[pos + 9:pos + 9 + length]))
        pos += 9 + length
    return out, pos


def _str(body: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", body, pos)
    return body[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def _bytes_map(body: bytes, pos: int) -> tuple[dict[str, str], int]:
    (size,) = struct.unpack_from("<I", body, pos)
    end = pos + 4 + size
    pos += 4
    out = {}
    while pos < end:
        k, pos = _str(body, pos)
        v, pos = _str(body, pos)
        out[k] = v
    return out, end


def repair(bag_dir: str | Path) -> RepairReport:
    """Make a bag whose writer was killed readable (see the module docstring).

    Keeps every complete message record; a torn record at the end is dropped. Writes the repaired
    MCAP to a temporary file and atomically replaces the original, then regenerates metadata.yaml.
    """
    bag_dir = Path(bag_dir)
    files = sorted(bag_dir.glob("*.mcap"))
    if len(files) != 1:
        raise FileNotFoundError(f"expected one .mcap file in {bag_dir}, found {len(files)}")
    path = files[0]
    data = path.read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise ValueError(f"{path} is not an MCAP file")
    records, _ = _iter_records(data, len(MCAP_MAGIC))
    schemas: dict[int, tuple[str, str, bytes]] = {}
    channels: dict[int, tuple[str, int, str, dict[str, str]]] = {}
    messages: list[tuple[int, int, int, int, bytes]] = []
    finished = any(op == _OP_FOOTER for op, _ in records) and data.endswith(MCAP_MAGIC)

    def take(op: int, body: bytes) -> None:
        if op == 0x03:  # Schema
            sid = struct.unpack_from("<H", body, 0)[0]
            name, p = _str(body, 2)
            enc, p = _str(body, p)
            (n,) = struct.unpack_from("<I", body, p)
            schemas[sid] = (name, enc, body[p + 4:p + 4 + n])
        elif op == 0x04:  # Channel
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, p = _str(body, 4)
            enc, p = _str(body, p)
            meta, _ = _bytes_map(body, p)
            channels[cid] = (topic, sid, enc, meta)
        elif op == 0x05:  # Message
            cid, seq, log_t, pub_t = struct.unpack_from("<HIQQ", body, 0)
            messages.append((cid, seq, log_t, pub_t, body[22:]))
        elif op == 0x06:  # Chunk (uncompressed only: the recorder writes none compressed)
            _s, _e, _usize, _crc = struct.unpack_from("<QQQI", body, 0)
            comp, p = _str(body, 28)
            (n,) = struct.unpack_from("<Q", body, p)
            if comp:
                raise ValueError(f"compressed chunk ({comp}) in {path}: not written by the recorder")
            inner, _ = _iter_records(body[p + 8:p + 8 + n], 0)
            for iop, ibody in inner:
                take(iop, ibody)

    for op, body in records:
        if op in (_OP_DATA_END, _OP_FOOTER):
            break
        take(op, body)
    counts: dict[int, int] = {}
    for cid, *_ in messages:
        counts[cid] = counts.get(cid, 0) + 1
    tmp = path.with_suffix(".mcap.repair")
    with tmp.open("wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start(profile="ros2", library="planner_scp choreographer_sim recorder (repaired)")
        sid_map = {sid: w.register_schema(name, enc, body) for sid, (name, enc, body) in schemas.items()}
        cid_map = {cid: w.register_channel(topic, enc, sid_map.get(sid, 0), meta)
                   for cid, (topic, sid, enc, meta) in channels.items()}
        for cid, seq, log_t, pub_t, payload in messages:
            if cid in cid_map:
                w.add_message(cid_map[cid], log_t, payload, pub_t, seq)
        w.finish()
    os.replace(tmp, path)
    topics = []
    for cid, (topic, sid, _enc, meta) in channels.items():
        qos_text = meta.get("offered_qos_profiles", "")
        topics.append((topic, schemas.get(sid, ("", "", b""))[0], meta.get("topic_type_hash", ""),
                       yaml.safe_load(qos_text) if qos_text else [], counts.get(cid, 0)))
    times = [m[2] for m in messages]
    run_id = bag_dir.name
    write_metadata(bag_dir, metadata_dict(path.name, topics, min(times, default=0), max(times, default=0),
                                          {"run_id": run_id, "complete": "true", "repaired": "true"}))
    return RepairReport(path, len(messages), {channels[c][0]: n for c, n in counts.items()}, True,
                        "" if not finished else "the file was complete; rewritten anyway")


def lost_messages(bag_dir: str | Path) -> dict[str, int]:
    """Messages each topic lost between its publisher and the recorder, from the gaps in the publication
    sequence numbers the recorder stored with every message (the DDS writer's count).

    Only topics whose recorded sequence numbers rise throughout are counted: those have one writer (a
    topic with several, such as /rosout, interleaves their counts and is left out). Messages published
    before the recorder subscribed are not gaps and do not count.
    """
    from mcap.reader import NonSeekingReader

    last: dict[str, int] = {}
    lost: dict[str, int] = {}
    mixed: set[str] = set()
    for path in sorted(Path(bag_dir).glob("*.mcap")):
        with path.open("rb") as fh:
            for _schema, channel, message in NonSeekingReader(fh).iter_messages():
                topic, seq = channel.topic, message.sequence
                if topic in mixed:
                    continue
                if topic in last:
                    if seq <= last[topic]:
                        mixed.add(topic)
                        lost.pop(topic, None)
                        continue
                    lost[topic] += seq - last[topic] - 1
                else:
                    lost[topic] = 0
                last[topic] = seq
    return lost


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m choreographer_sim.bag repair <bag_dir>``: make a torn bag readable (no ROS needed)."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="python -m choreographer_sim.bag", description="rosbag2/MCAP bag tools")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("repair", help="make a bag whose recorder was killed readable (rewrites the .mcap)")
    rep.add_argument("bag", help="bag directory (the one holding metadata.yaml)")
    args = parser.parse_args(argv)
    try:
        report = repair(args.bag)
    except (FileNotFoundError, ValueError) as exc:
        print(f"repair: {exc}", file=sys.stderr)
        return 2
    topics = ", ".join(f"{t} {n}" for t, n in sorted(report.topics.items()))
    print(f"repaired {report.path}: {report.messages} messages ({topics}) {report.note}".rstrip())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
