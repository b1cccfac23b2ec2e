"""Everything in one process: recorder, planner_scp, trapezoidal planner, simulator, choreographer.

:class:`SimSystem` builds the nodes on one private, loopback-only ROS context and spins them in
a background executor; :class:`MotionClient` is a small node that sends MOVE goals and collects
the results (what the executive does on Astrobee). Used by ``choreographer_sim`` (main.py), the
tests and the benchmark::

    with SimSystem(domain_id=lease.domain_id, bag_root="bags") as system:
        system.wait_ready()
        goal = system.client.send_move([((11.2, -6.8, 5.0), (0, 0, 0, 1))])
        code, message, values = system.client.wait_result(goal, timeout_s=60)

The recorder is created first so that it is subscribed before anything is published; parameters
come from config/planner_scp.yaml and config/choreographer_sim.yaml, then the ``*_params``
dictionaries given here (which win).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from choreographer_sim import motion
from choreographer_sim.ros.choreographer import ChoreographerNode
from choreographer_sim.ros.recorder import RecorderNode
from choreographer_sim.ros.sim_node import SimulatorNode
from choreographer_sim.ros.trapezoidal_node import TrapezoidalPlannerNode
from planner_scp.files.resources import config_dir
from planner_scp.ros import convert as rc
from planner_scp.ros.interface import GoalId
from planner_scp.ros.node import PlannerNode
from planner_scp.ros.params import PARAMETERS as PLANNER_PARAMETERS
from planner_scp.ros.qos import RELIABLE
from planner_scp.ros.runtime import RosRuntime

#: how the planner is started when it runs in a process of its own (the executable's entry point)
PLANNER_PROCESS = "import sys; from planner_scp.ros.node import main; sys.exit(main())"

#: Topics a run records (wait_ready waits until the recorder has each one).
CORE_TOPICS = ("/mob/motion/result", "/mob/state", "/loc/pose", "/loc/truth/pose", "/gnc/ekf", "/gnc/ctl/command",
               "/mob/mapper/zones", "/mob/planner/register", "/rosout", "/parameter_events")


def to_parameters(values: Mapping[str, Any] | None, kinds: Mapping[str, str] | None = None) -> list[Parameter]:
    """ROS parameters from plain values; ``kinds`` (name -> 'double', ...) turns ints into doubles where needed."""
    out = []
    for name, value in (values or {}).items():
        kind = (kinds or {}).get(name)
        if isinstance(value, (list, tuple)):
            out.append(Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value]))
        elif kind == "double" and isinstance(value, int) and not isinstance(value, bool):
            out.append(Parameter(name, Parameter.Type.DOUBLE, float(value)))
        else:
            out.append(Parameter(name, value=value))
    return out


def default_params_files() -> list[str]:
    """The shipped parameter files, loaded before any the user passes."""
    try:
        cfg = config_dir()
    except FileNotFoundError:
        return []
    return [str(p) for p in (cfg / "planner_scp.yaml", cfg / "choreographer_sim.yaml") if p.is_file()]


class MotionClient(Node):
    """Sends MOVE goals on mob/motion/goal and collects mob/motion/result (thread-safe)."""

    def __init__(self, *, context: Any = None, node_name: str = "motion_client") -> None:
        super().__init__(node_name, context=context)
        self._cond = threading.Condition()
        self.results: dict[str, tuple[int, str, dict[str, str]]] = {}
        self.states: list[str] = []
        self._pub = self.create_publisher(PathMsg, "mob/motion/goal", RELIABLE)
        self._pub_cancel = self.create_publisher(Header, "mob/motion/cancel", RELIABLE)
        self.create_subscription(DiagnosticStatus, "mob/motion/result", self._on_result, RELIABLE)
        self._last_ns = 0

    def _on_result(self, msg: DiagnosticStatus) -> None:
        values = rc.status_values(msg)
        with self._cond:
            self.results[values.get("goal_id", "")] = (int(values.get("response", "-999")), msg.message, values)
            self._cond.notify_all()

    def connected(self) -> bool:
        """Whether our goal publisher has matched every subscriber the graph shows on its topic.

        The choreographer and the recorder both subscribe; DDS matches each side on its own, so the
        recorder can see our publisher (and report the topic recorded) before our publisher sees the
        recorder, and a goal published in between reaches the choreographer but not the bag.
        """
        matched = self._pub.get_subscription_count()
        return matched > 0 and matched >= len(self.get_subscriptions_info_by_topic(self._pub.topic_name))

    def send_move(self, states: Sequence[tuple[Sequence[float], Sequence[float]]], frame_id: str = "world") -> GoalId:
        """Publish a MOVE through ``states`` [(position, quaternion xyzw), ...]; returns its goal id."""
        ns = max(time.time_ns(), self._last_ns + 1)
        self._last_ns = ns
        stamp = rc.ns_to_stamp(ns)
        self._pub.publish(rc.make_path(states, stamp, frame_id))
        return rc.goal_id_of(stamp)

    def cancel(self, goal_id: GoalId) -> None:
        """Cancel the motion goal ``goal_id``."""
        self._pub_cancel.publish(rc.header(rc.goal_stamp(goal_id)))

    def wait_result(self, goal_id: GoalId, timeout_s: float = 60.0) -> tuple[int, str, dict[str, str]]:
        """(response code, message, values) of ``goal_id``; TimeoutError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        key = str(goal_id)
        with self._cond:
            while key not in self.results:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no motion result for goal {key} within {timeout_s:g} s")
                self._cond.wait(min(left, 0.1))
            return self.results[key]


def _start_planner_process(domain_id: int, params_files: Sequence[str], params: Mapping[str, Any] | None,
                           log: Path) -> subprocess.Popen:
    """The planner_scp node in a process of its own, on ``domain_id`` over loopback, output to ``log``."""
    from planner_scp.ros.env import loopback_environment

    args = [sys.executable, "-c", PLANNER_PROCESS, "--ros-args"]
    for f in params_files:
        args += ["--params-file", f]
    for name, value in (params or {}).items():
        args += ["-p", f"{name}:={value}"]
    log.parent.mkdir(parents=True, exist_ok=True)
    log_file = log.open("w")
    proc = subprocess.Popen(args, env=loopback_environment(domain_id), stdout=log_file, stderr=subprocess.STDOUT)
    proc.log_file, proc.log_path = log_file, str(log)  # closed and named by SimSystem
    return proc


class SimSystem:
    """The one-process system (see the module docstring); with ``planner_process`` the planner_scp node
    runs in a process of its own instead (as Astrobee's planner runs in its own nodelet): in one CPython
    process its plans share the GIL with the simulator, the recorder and the executor, and at a real-time
    factor of 10 they ran several times slower than alone (bench/gil_contention.py has the mechanism)."""

    def __init__(self, *, domain_id: int | None = None, with_planner: bool = True, record: bool = True,
                 bag_root: str | Path = "bags", run_id: str = "",
                 planner_params: Mapping[str, Any] | None = None,
                 choreographer_params: Mapping[str, Any] | None = None,
                 simulator_params: Mapping[str, Any] | None = None,
                 trapezoidal_params: Mapping[str, Any] | None = None,
                 params_files: Sequence[str] | None = None, ros_args: Sequence[str] = (), threads: int = 4,
                 planner_process: bool = False) -> None:
        files = default_params_files() if params_files is None else list(params_files)
        self.planner_process: subprocess.Popen | None = None
        args = ["choreographer_sim", "--ros-args"]
        for f in files:
            args += ["--params-file", f]
        args += list(ros_args)
        self.runtime = RosRuntime(domain_id, args=args, threads=threads)
        ctx = self.runtime.context
        try:
            self.recorder = self.runtime.add(RecorderNode(bag_root, run_id, context=ctx), own_thread=True) \
                if record else None
            planner_kinds = {n: s.kind for n, s in PLANNER_PARAMETERS.items()}
            self.planner = None
            if with_planner and planner_process:
                log = Path(bag_root) / f"{run_id or 'run'}.planner_scp.log"
                self.planner_process = _start_planner_process(self.runtime.domain_id, files, planner_params, log)
            elif with_planner:
                self.planner = self.runtime.add(PlannerNode(
                    context=ctx, parameter_overrides=to_parameters(planner_params, planner_kinds)))
            self.trapezoidal = self.runtime.add(TrapezoidalPlannerNode(
                context=ctx, parameter_overrides=to_parameters(trapezoidal_params)))
            self.simulator = self.runtime.add(SimulatorNode(
                context=ctx, parameter_overrides=to_parameters(simulator_params)))
            chor_kinds = {n: s.kind for n, s in motion.PARAMETERS.items()}
            self.choreographer = self.runtime.add(ChoreographerNode(
                self.simulator, context=ctx, parameter_overrides=to_parameters(choreographer_params, chor_kinds)))
            self.client = self.runtime.add(MotionClient(context=ctx), own_thread=True)
        except BaseException:
            self._stop_planner_process()
            self.runtime.close()
            raise

    @property
    def domain_id(self) -> int:
        """The ROS domain id of this system."""
        return self.runtime.domain_id

    @property
    def bag_path(self) -> Path | None:
        """The bag directory of this run (None without a recorder)."""
        return self.recorder.bag_path if self.recorder is not None else None

    def wait_ready(self, timeout_s: float = 20.0, planners: Sequence[str] | None = None,
                   topics: Sequence[str] = CORE_TOPICS) -> None:
        """Until planners are registered and reachable, a pose is known, the client is connected and the
        recorder records ``topics`` and every other topic that has a publisher (so that nothing a run
        publishes from now on is lost); TimeoutError names what is missing."""
        with_scp = self.planner is not None or self.planner_process is not None
        wanted = list(planners) if planners is not None else (["scp", "trapezoidal"] if with_scp else ["trapezoidal"])
        deadline = time.monotonic() + timeout_s
        while True:
            missing = [f"planner {p}" for p in wanted if not self.choreographer.planner_ready(p)]
            if self.choreographer.current_pose() is None:
                missing.append("robot pose")
            if not self.client.connected():
                missing.append("motion client")
            if self.recorder is not None:
                missing += [f"recording {t}" for t in topics if not self.recorder.recording(t)]
                if not missing:  # and every other topic that has a publisher by now
                    missing += [f"recording {t}" for t in self.recorder.caught_up()]
            if self.planner_process is not None and self.planner_process.poll() is not None:
                raise RuntimeError(f"the planner process exited with {self.planner_process.returncode} "
                                   f"(log: {self._planner_log})")
            if not missing:
                return
            if time.monotonic() > deadline:
                raise TimeoutError(f"system not ready after {timeout_s:g} s: missing {', '.join(missing)}")
            time.sleep(0.05)

    def move(self, states: Sequence[tuple[Sequence[float], Sequence[float]]],
             timeout_s: float = 120.0) -> tuple[int, str, dict[str, str]]:
        """Send a MOVE and wait for its result."""
        return self.client.wait_result(self.client.send_move(states), timeout_s)

    @property
    def _planner_log(self) -> str:
        return getattr(self.planner_process, "log_path", "")

    def _stop_planner_process(self) -> None:
        """SIGINT (the node unregisters), then SIGKILL if it has not ended within 10 s."""
        proc, self.planner_process = self.planner_process, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
        proc.log_file.close()

    def close(self) -> None:
        """Stop everything. The other nodes stop first (a planner process too) and the recorder drains its
        queues, then writes the final bag summary, so the last messages of the run are in the bag."""
        self._stop_planner_process()
        if self.recorder is not None and not self.runtime.closed:
            for node in self.runtime.nodes:
                if node is not self.recorder:
                    self.runtime.executor.remove_node(node)
            self.recorder.wait_quiet()
        self.runtime.close()

    def __enter__(self) -> SimSystem:  # noqa: PYI034 - typing.Self needs Python 3.11
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
