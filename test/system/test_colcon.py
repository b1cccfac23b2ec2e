"""A ROS 2 user's way in: ``colcon build`` of a fresh copy of the package, ``colcon test`` of its marked fast
subset, and the installed ``lib/planner_scp/planner_scp`` answering a plan goal.

colcon comes from pip, in a virtual environment of its own with setuptools < 80 (``make colcon``, which
``make test`` runs first, creates ``.colcon-venv``; or set ``PLANNER_SCP_COLCON`` to a colcon
executable). Where neither is there the test is skipped. One build for the whole module (the suite
runs on two cores); the installed executables run with this Python, which has the dependencies, and
``PYTHONPATH`` = the install's site-packages (no setup.bash here: the ROS 2 CLI is not on PyPI).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import GOAL, START, hard_timeout, make_collector, wait_for

from planner_scp.ros import env as ros_env

ROOT = Path(__file__).resolve().parents[2]
EXECUTABLES = ("planner_scp", "choreographer", "simulator", "planner_trapezoidal", "recorder", "mission",
               "choreographer_sim", "planner-scp")


def _colcon() -> Path | None:
    given = os.environ.get("PLANNER_SCP_COLCON")
    for candidate in (given, ROOT / ".colcon-venv" / "bin" / "colcon", shutil.which("colcon")):
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    return None


COLCON = _colcon()
pytestmark = [pytest.mark.ros, pytest.mark.skipif(COLCON is None, reason="colcon not installed (make colcon)")]


def _tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=False)
    if out.returncode != 0:  # not a git checkout: copy what is there, but none of the caches
        return [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()
                and not {".git", ".venv", ".colcon-venv", "build", "install", "log", "__pycache__"} & set(p.parts)]
    return [f for f in out.stdout.decode().split("\0") if f and (ROOT / f).is_file()]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "planner_scp"
    for rel in _tracked_files():
        if rel.startswith(("bench/results/", "bench/learning/", "bench/mission/")):
            continue
        dst = src / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dst)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_"))}
    env["PATH"] = str(COLCON.parent) + os.pathsep + env.get("PATH", "")
    t0 = time.monotonic()
    build = subprocess.run([str(COLCON), "build", "--packages-select", "planner_scp"], cwd=ws, env=env,
                           capture_output=True, text=True, timeout=300, check=False)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    print(f"colcon build: {time.monotonic() - t0:.1f} s")
    return ws


def _site_packages(ws: Path) -> Path:
    found = sorted((ws / "install" / "planner_scp" / "lib").glob("python3*/site-packages"))
    assert found, "no site-packages in the install"
    return found[0]


def test_colcon_build_installs_executables_launch_files_config_and_license(workspace):
    prefix = workspace / "install" / "planner_scp"
    for name in EXECUTABLES:  # what ros2 run planner_scp <name> starts
        assert (prefix / "lib" / "planner_scp" / name).is_file(), name
    share = prefix / "share" / "planner_scp"
    for rel in ("package.xml", "LICENSE", "launch/planner.launch.py", "launch/stack.launch.py",
                "config/planner_scp.yaml", "config/choreographer_sim.yaml", "config/zones/iss.yaml",
                "config/fastdds_localhost.xml"):
        assert (share / rel).is_file(), rel
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "planner_scp").is_file()
    assert (_site_packages(workspace) / "planner_scp" / "models" / "default.pt").is_file()


def test_colcon_test_runs_the_marked_fast_subset(workspace):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_"))}
    run = subprocess.run([str(COLCON), "test", "--packages-select", "planner_scp", "--pytest-args", "-m", "colcon",
                          "-p", "no:cacheprovider"], cwd=workspace, env=env, capture_output=True, text=True,
                         timeout=300, check=False)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    result = subprocess.run([str(COLCON), "test-result", "--all", "--verbose"], cwd=workspace, env=env,
                            capture_output=True, text=True, timeout=60, check=False)
    summary = result.stdout.strip().splitlines()[-1] if result.stdout.strip() else result.stderr
    assert result.returncode == 0 and " 0 errors, 0 failures" in summary, result.stdout[-3000:]
    assert not summary.startswith("Summary: 0 tests"), summary


def test_the_installed_planner_answers_a_plan_goal(workspace):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from nav_msgs.msg import Path as PathMsg

    from planner_scp.ros import convert as rc
    from planner_scp.ros.interface import plan_topic
    from planner_scp.ros.qos import RELIABLE
    from planner_scp.ros.runtime import RosRuntime

    prefix = workspace / "install" / "planner_scp"
    with hard_timeout(120), ros_env.reserve_domain_id() as lease:
        env = ros_env.loopback_environment(lease.domain_id)
        env["PYTHONPATH"] = str(_site_packages(workspace))
        env["AMENT_PREFIX_PATH"] = str(prefix)
        probe = "import planner_scp.files.resources as r; print(r.__file__); print(r.config_dir())"
        where = subprocess.run([sys.executable, "-c", probe], env=env, cwd=workspace,
                               capture_output=True, text=True, timeout=60, check=True).stdout.split()
        assert where[0].startswith(str(prefix)) and where[1].startswith(str(prefix)), where  # the installed copy
        log = (workspace / "planner.log").open("w")
        proc = subprocess.Popen([sys.executable, str(prefix / "lib" / "planner_scp" / "planner_scp"), "--ros-args",
                                 "-p", "num_knots:=20", "-p", "initial_guess:=cold"], env=env, cwd=workspace,
                                stdout=log, stderr=subprocess.STDOUT)
        try:
            with RosRuntime(domain_id=lease.domain_id) as rt:
                col = rt.add(make_collector(rt.context, {plan_topic("scp", "status"): (DiagnosticStatus, RELIABLE)}))
                client = rt.add(rclpy.create_node("colcon_client", context=rt.context))
                pub = client.create_publisher(PathMsg, plan_topic("scp", "goal"), RELIABLE)
                wait_for(lambda: col.matched() and pub.get_subscription_count() > 0, 60, "the installed planner")
                stamp = rc.ns_to_stamp(time.time_ns())
                pub.publish(rc.make_path([START, GOAL], stamp, "world"))
                status = wait_for(lambda: next((rc.status_values(m) for m in col.get(plan_topic("scp", "status"))
                                                if rc.status_values(m).get("goal_id") == str(rc.goal_id_of(stamp))),
                                               None), 60, "the plan's status")
            assert status["response"] == "1" and status["num_knots"] == "20", status
        finally:
            proc.terminate()
            proc.wait(20)
            log.close()
