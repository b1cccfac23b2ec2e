"""Subcommands that choreographer_sim adds to ``planner-scp``: ``analyze`` and ``mission``."""

from __future__ import annotations

import argparse
import sys


def _cmd_analyze(args: argparse.Namespace) -> int:
    from choreographer_sim.analysis.flightlog import BagError
    from choreographer_sim.analysis.report import analyze

    try:
        summary = analyze(args.bags, args.output)
    except BagError as exc:
        print(f"planner-scp analyze: {exc}", file=sys.stderr)
        return 2
    print(f"report: {args.output}/report.html ({summary['labelled_plans']} plans, {summary['legs']} legs, "
          f"{summary['aborted_legs']} aborted) from {len(summary['bags'])} bag(s)")
    return 0


def _cmd_mission(args: argparse.Namespace) -> int:
    from choreographer_sim.ros.mission import run_mission_cli

    return run_mission_cli(args)


def _niceness(text: str) -> int:
    """``--stack-niceness``: a whole number from 0 (leave the priority) to 19 (the lowest)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not 0 <= value <= 19:
        raise argparse.ArgumentTypeError(f"{value} is outside 0..19")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("analyze", help="post-flight analysis from bags: Table I, figures, HTML report")
    p.add_argument("bags", nargs="+", help="rosbag2 directories (metadata.yaml + .mcap)")
    p.add_argument("-o", "--output", required=True, help="report directory")
    p.set_defaults(func=_cmd_analyze)
    m = sub.add_parser("mission", help="replay a scripted test session (e.g. config/missions/iss_conops.yaml)")
    m.add_argument("mission", help="mission file (YAML)")
    m.add_argument("--bag-root", default=None, help="where the run's bag goes (default: the mission's bag_root)")
    m.add_argument("--only", default=None, help="comma-separated trajectory ids to fly (default: all)")
    m.add_argument("--report", default=None, help="also write the post-flight report into this directory")
    m.add_argument("--real-time-factor", type=float, default=None,
                   help="sim time per wall time (default: the mission file's real_time_factor, else 10)")
    m.add_argument("--stack-niceness", type=_niceness, default=None,
                   help="lower the priority of the simulator, choreographer and recorder by this much, so that "
                        "they give way to the planner's process (default 10; 0 leaves it)")
    m.set_defaults(func=_cmd_mission)
