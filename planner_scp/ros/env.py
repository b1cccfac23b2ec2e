"""The DDS environment of planner_scp's nodes: the user's ROS settings, or loopback only by default.

Two ways in, both before ``rclpy.init`` (before the first DDS participant of the process):

* **Node executables** (``planner_scp``, ``choreographer``, ``simulator``, ``planner_trapezoidal``,
  ``recorder``, ``mission``, ``choreographer_sim``) call :func:`configure_node_environment`. A node
  behaves like any ROS 2 node: it joins ``ROS_DOMAIN_ID`` (0 when unset) with the user's
  ``RMW_IMPLEMENTATION``, and honours the user's discovery settings
  (:data:`DISCOVERY_VARIABLES`: ``ROS_AUTOMATIC_DISCOVERY_RANGE``, ``ROS_STATIC_PEERS``,
  ``ROS_LOCALHOST_ONLY``, ``FASTDDS_DEFAULT_PROFILES_FILE``; also the older
  ``FASTRTPS_DEFAULT_PROFILES_FILE`` and ``ROS_DISCOVERY_SERVER``). Only where the user set *none*
  of them does the node fall back to the shipped loopback-only profile
  (``config/fastdds_localhost.xml`` + ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``): setting
  ``ROS_DOMAIN_ID`` alone keeps the loopback default. To open the nodes to a network, set any
  discovery variable, e.g. ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (README, "ROS environment").
* **Tests, benchmarks and ``make run``** choose, explicitly, a private domain and the loopback
  profile, overriding whatever the shell holds, so that they never leave this machine:
  :func:`configure_loopback` (this process), :func:`loopback_environment` (a child process),
  :func:`reserve_domain_id` (a domain id no other run on this machine holds) and
  ``python -m planner_scp.ros.env run -- CMD ...`` (all three for a command).

:func:`resolve_environment` computes what a node would use from a given environment mapping
without touching the process (that is how the domain-0 default is tested: nothing joins domain 0).
This module imports nothing from ROS: it must run before ROS is loaded.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import random
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: Domain ids handed out by :func:`reserve_domain_id`. Fast DDS maps domain d to UDP ports
#: 7400 + 250 d + ...; above 101 they run into the Linux ephemeral port range.
DOMAIN_ID_RANGE = range(1, 102)
#: ROS_DOMAIN_ID when the environment does not set it (every ROS 2 node's default).
DEFAULT_DOMAIN_ID = 0
#: The discovery settings a user may make; where any is set, the nodes leave DDS discovery to them.
DISCOVERY_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY",
                       "FASTDDS_DEFAULT_PROFILES_FILE")
#: Also the user's choice when set (the older profile variable, a Fast DDS discovery server).
OTHER_DISCOVERY_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_DISCOVERY_SERVER")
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


def parse_domain_id(text: str | int | None, name: str = "ROS_DOMAIN_ID") -> int:
    """A domain id from text (empty/None: :data:`DEFAULT_DOMAIN_ID`); ValueError names the variable."""
    if text is None or (isinstance(text, str) and not text.strip()):
        return DEFAULT_DOMAIN_ID
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"{name} must be an integer, got {text!r}") from None
    if not 0 <= value <= 232:
        raise ValueError(f"ROS domain id must be in [0, 232], got {value}")
    return value


@dataclass(frozen=True)
class RosEnvironment:
    """What a node started in a given environment uses (see :func:`resolve_environment`)."""

    domain_id: int
    #: variables to add to the environment (empty when the user's discovery settings rule)
    additions: dict[str, str] = field(default_factory=dict)
    #: the user's discovery variables that were found set
    user_discovery: tuple[str, ...] = ()
    rmw: str = ""

    @property
    def loopback(self) -> bool:
        """Whether the shipped loopback-only profile applies."""
        return not self.user_discovery

    def describe(self) -> str:
        """One line for the node's log: domain, middleware, discovery."""
        rmw = self.rmw or "the default RMW"
        how = ("DDS on loopback only (config/fastdds_localhost.xml; set a discovery variable such as "
               "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to open it to a network)" if self.loopback
               else f"discovery as the environment sets it ({', '.join(self.user_discovery)})")
        return f"ROS_DOMAIN_ID={self.domain_id}, {rmw}, {how}"


def resolve_environment(environ: Mapping[str, str] | None = None) -> RosEnvironment:
    """What a node started in ``environ`` (default ``os.environ``) uses; changes nothing.

    Domain: ``ROS_DOMAIN_ID``, 0 when unset. RMW: the environment's. Discovery: the user's
    settings when any of :data:`DISCOVERY_VARIABLES` (or :data:`OTHER_DISCOVERY_VARIABLES`) is set
    (non-empty), else the shipped loopback-only profile.
    """
    env = os.environ if environ is None else environ
    domain = parse_domain_id(env.get("ROS_DOMAIN_ID"))
    user = tuple(k for k in (*DISCOVERY_VARIABLES, *OTHER_DISCOVERY_VARIABLES) if env.get(k, "").strip())
    additions: dict[str, str] = {}
    if not user:
        additions = {"FASTDDS_DEFAULT_PROFILES_FILE": str(profile_path()), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return RosEnvironment(domain, additions, user, env.get("RMW_IMPLEMENTATION", "").strip())


def configure_node_environment(environ: dict[str, str] | None = None) -> RosEnvironment:
    """:func:`resolve_environment` applied to ``environ`` (default ``os.environ``): adds the loopback
    defaults where the user set no discovery variable; the domain, RMW and user settings stay."""
    env = os.environ if environ is None else environ
    resolved = resolve_environment(env)
    env.update(resolved.additions)
    return resolved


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

    def keep_across_exec(self) -> None:
        """Let a program started with ``os.exec*`` inherit the lock (it is held until that program ends)."""
        if self._fd is not None:
            os.set_inheritable(self._fd, True)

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


_CLEARED = ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "ROS_DISCOVERY_SERVER", "FASTRTPS_DEFAULT_PROFILES_FILE")


def loopback_environment(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default ``os.environ``) with the loopback-only DDS variables forced, for a child process
    of a test, a benchmark or ``make run`` (the user's discovery settings are dropped)."""
    env = dict(os.environ if base is None else base)
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile_path())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"  # the profile is a Fast DDS file
    for key in _CLEARED:  # ROS_LOCALHOST_ONLY would override the discovery range with a warning
        env.pop(key, None)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    return env


def configure_loopback(domain_id: int | None = None, *, export_domain: bool = True) -> int:
    """Force the loopback-only DDS variables in this process (tests, benchmarks); returns the domain id.

    ``domain_id`` wins; otherwise an existing ``ROS_DOMAIN_ID`` is kept; otherwise a free id is
    reserved for the lifetime of the process (never 0). ``export_domain=False`` leaves
    ``ROS_DOMAIN_ID`` alone (for callers that pass the id to ``rclpy.init(domain_id=...)`` themselves).
    """
    global _PROCESS_LEASE
    if domain_id is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if text:
            domain_id = parse_domain_id(text)
        else:
            if _PROCESS_LEASE is None:
                _PROCESS_LEASE = reserve_domain_id()
            domain_id = _PROCESS_LEASE.domain_id
    domain_id = parse_domain_id(domain_id, "domain_id")
    env = loopback_environment(domain_id if export_domain else None, base={})
    for key in _CLEARED:
        os.environ.pop(key, None)
    os.environ.update(env)
    return domain_id


def run_private(command: Sequence[str]) -> int:
    """Exec ``command`` on a private domain (reserved, held until it ends) with the loopback profile."""
    if not command:
        raise SystemExit("usage: python -m planner_scp.ros.env run -- COMMAND [ARG ...]")
    lease = reserve_domain_id()
    lease.keep_across_exec()
    env = loopback_environment(lease.domain_id)
    print(f"planner_scp: private ROS_DOMAIN_ID={lease.domain_id}, DDS on loopback only", file=sys.stderr, flush=True)
    os.execvpe(command[0], list(command), env)
    return 127  # not reached


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m planner_scp.ros.env`` prints what a node started here would use;
    ``python -m planner_scp.ros.env run -- CMD ...`` runs CMD on a private loopback-only domain."""
    parser = argparse.ArgumentParser(prog="python -m planner_scp.ros.env", description=main.__doc__)
    sub = parser.add_subparsers(dest="command")
    run = sub.add_parser("run", help="run a command on a private domain with the loopback profile")
    run.add_argument("argv", nargs=argparse.REMAINDER)
    args = parser.parse_args(argv)
    if args.command == "run":
        cmd = args.argv[1:] if args.argv[:1] == ["--"] else args.argv
        return run_private(cmd)
    print(resolve_environment().describe())
    return 0


if __name__ == "__main__":
    sys.exit(main())
