"""One executable per node: ``choreographer``, ``simulator``, ``planner_trapezoidal``, ``recorder``.

What ``ros2 run planner_scp <name>`` starts (installed under ``lib/planner_scp``); each loads
``config/choreographer_sim.yaml`` (its node's section) before any ``--params-file`` the user passes
and runs until SIGINT/SIGTERM. Together with ``planner_scp`` they make the stand-in stack as
separate processes (``launch/stack.launch.py``); the choreographer then flies through the
simulator's ``gnc/control/*`` topics (:mod:`choreographer_sim.ros.control`) instead of a call.

    choreographer [--ros-args ...]
    simulator [--ros-args -p real_time_factor:=10 ...]
    planner_trapezoidal [--ros-args ...]
    recorder [--bag-dir bags] [--run-id NAME] [--ros-args ...]   # every topic into bags/<run id>/

Each honours the user's ROS environment (ROS_DOMAIN_ID, 0 when unset; RMW; discovery settings;
loopback-only where none is set: :mod:`planner_scp.ros.env`).
"""

from __future__ import annotations

import argparse
import faulthandler
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.exceptions import ParameterException

from planner_scp.ros.env import configure_node_environment

PARAMS_FILE = "choreographer_sim.yaml"
#: once asked to stop, a node process that has not exited after this long prints every thread's stack
#: to its log and exits with status 1 (faulthandler's watchdog): a stuck teardown never hangs its caller
SHUTDOWN_GRACE_S = 20.0


def _split(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(our options, ROS arguments after --ros-args)."""
    argv = list(argv)
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i:]
    return argv, []


def ros_arguments(prog: str, ros_args: Sequence[str], params_file: str = PARAMS_FILE) -> list[str]:
    """rclpy's argv: the shipped parameter file first, then the user's ``--ros-args ...`` (which win)."""
    from planner_scp.files.resources import config_dir

    args = [prog]
    try:
        path = config_dir() / params_file
        if path.is_file():
            args += ["--ros-args", "--params-file", str(path), "--"]
    except FileNotFoundError:
        pass
    return args + list(ros_args)


def spin_node(prog: str, make: Callable[[Any], Any], ros_args: Sequence[str], params_file: str = PARAMS_FILE) -> int:
    """Init rclpy in the user's ROS environment, build the node with ``make(context)``, spin until SIGINT/SIGTERM.

    The signals only set a flag that the spin loop polls every 0.1 s, so a node without timers (the
    trapezoidal planner) stops as promptly as the others and every node is destroyed in order (the
    recorder's bag gets its final summary). A teardown that takes longer than ``SHUTDOWN_GRACE_S``
    ends the process with every thread's stack in its log, so that a stuck DDS or executor shutdown
    never hangs whoever stopped it and names the call it stuck in.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    ros_env = configure_node_environment()
    context = rclpy.Context()
    rclpy.init(args=ros_arguments(prog, ros_args, params_file), context=context, domain_id=ros_env.domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = make(context)
    except (ValueError, OSError, ParameterException) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        rclpy.try_shutdown(context=context)
        return 2
    node.get_logger().info(ros_env.describe())
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(node)
    stop = threading.Event()

    def _on_signal(*_: Any) -> None:
        if not stop.is_set():
            faulthandler.dump_traceback_later(SHUTDOWN_GRACE_S, exit=True)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)
    try:
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
        drain = getattr(node, "quiet", None)  # the recorder: take what is still queued before closing the bag
        deadline = time.monotonic() + 5.0
        while drain is not None and not drain() and context.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


def _main(prog: str, doc: str, make: Callable[[Any, argparse.Namespace], Any], argv: Sequence[str] | None,
          options: Callable[[argparse.ArgumentParser], None] | None = None) -> int:
    """Parse our options (before ``--ros-args``), then :func:`spin_node` the node ``make(context, args)``."""
    ours, ros_args = _split(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog=prog, description=doc)
    if options is not None:
        options(parser)
    args = parser.parse_args(ours)
    return spin_node(prog, lambda context: make(context, args), ros_args)


def _choreographer(context: Any, args: argparse.Namespace) -> Any:
    from choreographer_sim.ros.choreographer import ChoreographerNode
    from choreographer_sim.ros.control import RemoteControl

    node = ChoreographerNode(None, context=context)
    node.control = RemoteControl(node)
    return node


def _simulator(context: Any, args: argparse.Namespace) -> Any:
    from choreographer_sim.ros.control import ControlServer
    from choreographer_sim.ros.sim_node import SimulatorNode

    node = SimulatorNode(context=context)
    node.control_server = ControlServer(node)
    return node


def _trapezoidal(context: Any, args: argparse.Namespace) -> Any:
    from choreographer_sim.ros.trapezoidal_node import TrapezoidalPlannerNode

    return TrapezoidalPlannerNode(context=context)


def _recorder(context: Any, args: argparse.Namespace) -> Any:
    from choreographer_sim.ros.recorder import RecorderNode

    node = RecorderNode(args.bag_dir, args.run_id, context=context)
    print(f"recorder: bag {node.bag_path}", flush=True)
    return node


def _recorder_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bag-dir", default="bags", help="where the bag directory goes (default: bags/)")
    p.add_argument("--run-id", default="", help="bag name (default: run_<UTC time>_<random>)")


def choreographer_main(argv: Sequence[str] | None = None) -> int:
    """``choreographer``: Astrobee's choreographer, flying through ``gnc/control/*``."""
    return _main("choreographer", choreographer_main.__doc__, _choreographer, argv)


def simulator_main(argv: Sequence[str] | None = None) -> int:
    """``simulator``: the 6-DOF simulator, serving ``gnc/control/*`` and publishing loc/*, gnc/*, /clock."""
    return _main("simulator", simulator_main.__doc__, _simulator, argv)


def trapezoidal_main(argv: Sequence[str] | None = None) -> int:
    """``planner_trapezoidal``: Astrobee's trapezoidal planner, registered as ``trapezoidal``."""
    return _main("planner_trapezoidal", trapezoidal_main.__doc__, _trapezoidal, argv)


def recorder_main(argv: Sequence[str] | None = None) -> int:
    """``recorder``: every topic of the graph into one rosbag2/MCAP bag, ``<bag-dir>/<run-id>/``."""
    return _main("recorder", recorder_main.__doc__, _recorder, argv, _recorder_options)
