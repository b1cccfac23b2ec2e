"""``choreographer_sim``: choreographer + simulator + trapezoidal planner (+ planner_scp) in one process.

    choreographer_sim                                  # serve mob/motion/goal until Ctrl-C
    choreographer_sim --move 11.2 -6.8 5.0 0 0 0.2588 0.9659   # one MOVE, print the result, exit
    choreographer_sim --no-planner                     # planner_scp runs as its own process
    choreographer_sim --ros-args -p choreographer:planner:=trapezoidal --params-file my.yaml

The nodes honour the user's ROS environment (ROS_DOMAIN_ID, 0 when unset; RMW; discovery settings;
loopback-only DDS where none is set: planner_scp.ros.env); start another process (e.g. ``planner_scp``
with --no-planner) in the same environment to connect it. Every run records a bag under --bag-dir (default ``bags/``) named by
its run id; the exit status of --move is 0 on SUCCESS / ALREADY_THERE, 1 otherwise.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from planner_scp.ros.env import configure_node_environment


def build_parser() -> argparse.ArgumentParser:
    """The command-line options (``--ros-args`` and what follows go to ROS)."""
    p = argparse.ArgumentParser(prog="choreographer_sim", description=__doc__.splitlines()[0])
    p.add_argument("--move", nargs="+", type=float, metavar="V",
                   help="fly one MOVE to x y z [qx qy qz qw] and exit (repeat the option for more states)",
                   action="append")
    p.add_argument("--planner", help="registered planner to use (scp, trapezoidal)")
    p.add_argument("--no-planner", action="store_true", help="do not start planner_scp in this process")
    p.add_argument("--no-record", action="store_true", help="do not record a bag")
    p.add_argument("--bag-dir", default="bags", help="where run bags go (default: bags/)")
    p.add_argument("--run-id", default="", help="bag name (default: run_<UTC time>_<random>)")
    p.add_argument("--real-time-factor", type=float, help="sim seconds per wall second (default 1)")
    p.add_argument("--timeout", type=float, default=300.0, help="seconds to wait for a --move result")
    return p


def _states(moves: list[list[float]]) -> list[tuple[list[float], list[float]]]:
    out = []
    for m in moves:
        if len(m) not in (3, 7):
            raise SystemExit(f"choreographer_sim: --move takes 3 (x y z) or 7 (x y z qx qy qz qw) numbers, got {len(m)}")
        out.append((m[:3], m[3:] if len(m) == 7 else [0.0, 0.0, 0.0, 1.0]))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the one-process system; serve goals until Ctrl-C, or fly ``--move`` and exit."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i + 1:]
    args = build_parser().parse_args(argv)
    states = _states(args.move) if args.move else None
    ros_env = configure_node_environment()
    domain = ros_env.domain_id

    from choreographer_sim.ros.system import SimSystem

    chor = {"planner": args.planner} if args.planner else None
    sim = {"real_time_factor": args.real_time_factor} if args.real_time_factor else None
    system = SimSystem(domain_id=domain, with_planner=not args.no_planner, record=not args.no_record,
                       bag_root=args.bag_dir, run_id=args.run_id, choreographer_params=chor, simulator_params=sim,
                       ros_args=[a for a in ros_args if a != "--"])
    log = system.choreographer.get_logger()
    log.info(ros_env.describe() + ("" if not args.no_planner else
             f"; start the planner in the same environment: ROS_DOMAIN_ID={domain} planner_scp"))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    code = 0
    try:
        if states is None:
            while not stop.wait(0.2):
                pass
        else:
            wanted = [system.choreographer.get_parameter("planner").value]
            system.wait_ready(timeout_s=60.0, planners=wanted)
            goal = system.client.send_move(states)
            try:
                response, message, values = system.client.wait_result(goal, timeout_s=args.timeout)
            except TimeoutError as exc:
                print(f"choreographer_sim: {exc}", file=sys.stderr)
                return 1
            keys = ("planner", "plan_scp_iterations", "plan_qp_iterations", "plan_solve_time_s",
                    "segment_duration_s", "final_error_position", "final_error_attitude")
            detail = ", ".join(f"{k} {values[k]}" for k in keys if k in values)
            print(f"{values.get('response_name', response)} ({response}): {message}; {detail}")
            code = 0 if response > 0 else 1
    finally:
        bag = system.bag_path
        system.close()
        if bag is not None:
            print(f"bag: {bag}")
    return code


if __name__ == "__main__":
    sys.exit(main())
