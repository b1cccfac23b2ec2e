"""Keep DDS on this machine: the loopback-only environment every node, test and benchmark uses.

Fast DDS's default configuration announces itself by multicast on every network interface. Before
``rclpy.init`` (before the first DDS participant of the process, to be exact) call
:func:`configure_loopback`, which sets

* ``FASTDDS_DEFAULT_PROFILES_FILE`` to ``config/fastdds_localhost.xml`` (built-in transports off,
  UDPv4 whitelisted to 127.0.0.1, unicast discovery to the initial peer 127.0.0.1, no multicast);
* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (rmw_fastrtps then also clears every multicast
  locator and adds shared memory) and clears ``ROS_STATIC_PEERS``;
* ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp`` (the profile is a Fast DDS file);
* ``ROS_DOMAIN_ID``: kept when the caller set it (so separate processes can meet), otherwise a
  free id reserved for this run with a lock file (:func:`reserve_domain_id`), so that parallel
  runs on one machine never see each other.

For child processes use :func:`loopback_environment`, which returns the same variables as a dict.
This module imports nothing from ROS: it must run before ROS is loaded.
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

#: Domain ids handed out by :func:`reserve_domain_id`. Fast DDS maps domain d to UDP ports
#: 7400 + 250 d + ...; above 101 they run into the Linux ephemeral port range.
DOMAIN_ID_RANGE = range(1, 102)
PROFILE_FILE_NAME = "fastdds_localhost.xml"
_LOCK_DIR = Path(tempfile.gettempdir()) / "planner_scp_dds_domains"
_PROCESS_LEASE: DomainLease | None = None


def profile_path() -> Path:
    """The shipped loopback-only Fast DDS profile (``config/fastdds_localhost.xml``)."""
    from planner_scp.files.resources import config_dir

    path = config_dir() / PROFILE_FILE_NAME
    if not path.is_file():
        raise FileNotFoundError(f"Fast DDS loopback profile not found at {path}")
    return path


@dataclass
class DomainLease:
    """A ROS domain id held for this process (or one test) until :meth:`release`.

    The lease is an exclusive ``flock`` on ``$TMPDIR/planner_scp_dds_domains/domain_<id>.lock``:
    the kernel drops it when the process dies, so a crashed run never leaks an id.
    """

    domain_id: int
    _fd: int | None = None

    def release(self) -> None:
        """Give the domain id back (idempotent)."""
        if self._fd is not None:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None

    def __enter__(self) -> DomainLease:  # noqa: PYI034 - typing.Self needs Python 3.11
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def reserve_domain_id(exclude: set[int] | None = None) -> DomainLease:
    """Reserve a domain id no other planner_scp process on this machine holds right now."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(DOMAIN_ID_RANGE)
    start = random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little")).randrange(len(ids))
    for i in ids[start:] + ids[:start]:
        if exclude and i in exclude:
            continue
        fd = os.open(_LOCK_DIR / f"domain_{i}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainLease(i, fd)
    raise RuntimeError(f"no free ROS domain id in {DOMAIN_ID_RANGE.start}..{DOMAIN_ID_RANGE.stop - 1}")


def loopback_environment(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default ``os.environ``) plus the loopback-only DDS variables, for a child process."""
    env = dict(os.environ if base is None else base)
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile_path())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; would override the discovery range with a warning
    env.pop("ROS_DISCOVERY_SERVER", None)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    return env


def configure_loopback(domain_id: int | None = None, *, export_domain: bool = True) -> int:
    """Set the loopback-only DDS variables in this process and return the domain id in use.

    ``domain_id`` wins; otherwise an existing ``ROS_DOMAIN_ID`` is kept; otherwise a free id is
    reserved for the lifetime of the process. ``export_domain=False`` leaves ``ROS_DOMAIN_ID``
    alone (for callers that pass the id to ``rclpy.init(domain_id=...)`` themselves).
    Call before ``rclpy.init``.
    """
    global _PROCESS_LEASE
    if domain_id is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if text:
            try:
                domain_id = int(text)
            except ValueError:
                raise ValueError(f"ROS_DOMAIN_ID must be an integer, got {text!r}") from None
        else:
            if _PROCESS_LEASE is None:
                _PROCESS_LEASE = reserve_domain_id()
            domain_id = _PROCESS_LEASE.domain_id
    if not 0 <= int(domain_id) <= 232:
        raise ValueError(f"ROS domain id must be in [0, 232], got {domain_id}")
    env = loopback_environment(int(domain_id) if export_domain else None, base={})
    for key in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "ROS_DISCOVERY_SERVER", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        os.environ.pop(key, None)
    os.environ.update(env)
    return int(domain_id)
