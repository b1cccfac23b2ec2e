"""The DDS environment: a node honours the user's ROS settings (domain 0 when unset, RMW, discovery) and is
loopback-only where the user set none; tests stay on this machine: the profile, the helpers, domain leases,
a live participant. Nothing here joins domain 0: the default is tested through the resolving function and
through each executable's main with rclpy.init intercepted."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from ros_helpers import hard_timeout

from planner_scp.ros import env as ros_env

ROOT = Path(__file__).resolve().parents[2]
NS = {"d": "http://www.eprosima.com"}


def test_profile_is_loopback_only():
    root = ET.parse(ros_env.profile_path()).getroot()
    participant = root.find(".//d:participant", NS)
    assert participant.get("is_default_profile") == "true"
    assert participant.find(".//d:useBuiltinTransports", NS).text.strip() == "false"
    transports = root.findall(".//d:transport_descriptor", NS)
    assert [t.find("d:type", NS).text for t in transports] == ["UDPv4"]
    assert [a.text for a in transports[0].findall(".//d:interfaceWhiteList/d:address", NS)] == ["127.0.0.1"]
    addresses = [a.text for a in root.findall(".//d:locator//d:address", NS)]
    assert addresses and set(addresses) == {"127.0.0.1"}
    assert root.find(".//d:metatrafficMulticastLocatorList", NS) is None
    assert root.find(".//d:initialPeersList", NS) is not None


def test_environment_helper(monkeypatch):
    env = ros_env.loopback_environment(42, base={"ROS_STATIC_PEERS": "10.0.0.1", "ROS_LOCALHOST_ONLY": "0"})
    assert env["ROS_DOMAIN_ID"] == "42" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(ros_env.profile_path())
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert "ROS_STATIC_PEERS" not in env and "ROS_LOCALHOST_ONLY" not in env
    monkeypatch.setenv("ROS_DOMAIN_ID", "17")
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.168.1.2")
    assert ros_env.configure_loopback() == 17
    assert os.environ["ROS_DOMAIN_ID"] == "17" and "ROS_STATIC_PEERS" not in os.environ
    assert ros_env.configure_loopback(23, export_domain=False) == 23 and os.environ["ROS_DOMAIN_ID"] == "17"
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID must be an integer"):
        ros_env.configure_loopback()
    with pytest.raises(ValueError, match=r"\[0, 232\]"):
        ros_env.configure_loopback(500)


def test_domain_leases_are_exclusive():
    with ros_env.reserve_domain_id() as a, ros_env.reserve_domain_id() as b:
        assert a.domain_id != b.domain_id
        assert a.domain_id in ros_env.DOMAIN_ID_RANGE
        held = a.domain_id
    with ros_env.reserve_domain_id(exclude=set(ros_env.DOMAIN_ID_RANGE) - {held}) as c:
        assert c.domain_id == held  # released on exit


CHILD = """
import os, sys, time
from planner_scp.ros.runtime import RosRuntime
import rclpy
from std_msgs.msg import String
d = int(sys.argv[1])
rt = RosRuntime(domain_id=d)
a = rt.add(rclpy.create_node("a", context=rt.context))
b = rt.add(rclpy.create_node("b", context=rt.context))
got = []
b.create_subscription(String, "chatter", lambda m: got.append(m.data), 10)
pub = a.create_publisher(String, "chatter", 10)
t0 = time.time()
while not got and time.time() - t0 < 10:
    pub.publish(String(data="hi"))
    time.sleep(0.05)
inodes = set()
for fd in os.listdir("/proc/self/fd"):
    try:
        link = os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        continue
    if link.startswith("socket:["):
        inodes.add(link[8:-1])
base = 7400 + 250 * d
for line in open("/proc/net/udp").read().splitlines()[1:]:
    f = line.split()
    if f[9] in inodes:
        ip_hex, port_hex = f[1].split(":")
        port = int(port_hex, 16)
        if base <= port < base + 250:
            print("DDSPORT", ip_hex, port)
print("RECEIVED", len(got) > 0)
rt.close()
"""


@pytest.mark.ros
def test_a_participant_listens_on_loopback_only():
    with hard_timeout(60), ros_env.reserve_domain_id() as lease:
        env = ros_env.loopback_environment(lease.domain_id)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        out = subprocess.run([sys.executable, "-c", CHILD, str(lease.domain_id)], env=env, capture_output=True,
                             text=True, timeout=45, check=False)
        assert out.returncode == 0, out.stderr[-2000:]
        assert "RECEIVED True" in out.stdout
        assert "XMLPARSER" not in out.stderr and "Error" not in out.stderr, out.stderr[-2000:]
        ports = [line.split() for line in out.stdout.splitlines() if line.startswith("DDSPORT")]
        assert ports, out.stdout  # the discovery and user unicast ports of this domain
        assert {ip for _, ip, _ in ports} == {"0100007F"}, ports  # 127.0.0.1, never 0.0.0.0 or an interface


def test_a_node_honours_the_users_ros_environment():
    # nothing set: domain 0 (every ROS 2 node's default) and the shipped loopback-only profile
    default = ros_env.resolve_environment({})
    assert default.domain_id == 0 and default.loopback and default.rmw == ""
    assert default.additions == {"FASTDDS_DEFAULT_PROFILES_FILE": str(ros_env.profile_path()),
                                 "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    # a domain alone keeps the loopback default; the RMW is the user's
    mine = ros_env.resolve_environment({"ROS_DOMAIN_ID": "42", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert (mine.domain_id, mine.loopback, mine.rmw) == (42, True, "rmw_cyclonedds_cpp")
    assert "ROS_DOMAIN_ID=42" in mine.describe() and "loopback" in mine.describe()
    # any one discovery setting hands discovery to the user: nothing is added, nothing is overridden
    for key, value in (("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"), ("ROS_STATIC_PEERS", "192.168.1.7"),
                       ("ROS_LOCALHOST_ONLY", "1"), ("FASTDDS_DEFAULT_PROFILES_FILE", "/etc/my_profile.xml")):
        env = {"ROS_DOMAIN_ID": "3", key: value}
        resolved = ros_env.configure_node_environment(env)
        assert resolved.user_discovery == (key,) and not resolved.loopback and resolved.additions == {}
        assert env == {"ROS_DOMAIN_ID": "3", key: value}, key  # the user's environment, untouched
        assert key in resolved.describe()
    env: dict[str, str] = {}
    assert ros_env.configure_node_environment(env).domain_id == 0
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(ros_env.profile_path())
    assert "ROS_DOMAIN_ID" not in env  # the domain stays the user's (unset = 0)
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID must be an integer"):
        ros_env.resolve_environment({"ROS_DOMAIN_ID": "one"})
    with pytest.raises(ValueError, match=r"\[0, 232\]"):
        ros_env.resolve_environment({"ROS_DOMAIN_ID": "300"})


class _Intercepted(Exception):
    pass


@pytest.mark.ros
@pytest.mark.parametrize("entry", ["planner_scp.ros.node:main", "choreographer_sim.ros.nodes:choreographer_main",
                                   "choreographer_sim.ros.nodes:simulator_main",
                                   "choreographer_sim.ros.nodes:trapezoidal_main",
                                   "choreographer_sim.ros.nodes:recorder_main"])
def test_every_executable_joins_the_users_domain_zero_when_unset(entry, monkeypatch):
    """Each node executable hands rclpy the domain of the user's environment (ROS_DOMAIN_ID, 0 when unset) and
    adds the loopback profile only where no discovery variable is set; rclpy.init is intercepted, so no
    participant is created (the tests never join domain 0)."""
    import importlib

    import rclpy

    module, func = entry.split(":")
    main = getattr(importlib.import_module(module), func)
    seen: list[tuple[int | None, str | None]] = []

    def fake_init(*args, domain_id=None, **kw):
        seen.append((domain_id, os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE")))
        raise _Intercepted

    monkeypatch.setattr(rclpy, "init", fake_init)
    for key in (*ros_env.DISCOVERY_VARIABLES, *ros_env.OTHER_DISCOVERY_VARIABLES, "ROS_DOMAIN_ID"):
        monkeypatch.delenv(key, raising=False)
    with pytest.raises(_Intercepted):
        main([entry]) if module.endswith(".node") else main([])
    monkeypatch.setenv("ROS_DOMAIN_ID", "77")
    monkeypatch.setenv("ROS_STATIC_PEERS", "10.1.2.3")
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE")
    with pytest.raises(_Intercepted):
        main([entry]) if module.endswith(".node") else main([])
    assert seen == [(0, str(ros_env.profile_path())), (77, None)]
