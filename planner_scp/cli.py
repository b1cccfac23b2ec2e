"""``planner-scp`` command line: ``solve`` here, the learning pipeline's subcommands, and plugins'.

The learning room's ``dataset``/``train``/``evaluate``/``ood-fit`` come from
:mod:`planner_scp.learning.offline.cli`; other packages (choreographer_sim's ``mission`` and
``analyze``) add theirs through the ``planner_scp.cli`` entry-point group (setup.py), each a function
``register(subparsers)``, so the planner never names them. Bad input exits with status 2 and one line
naming the field.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points
from pathlib import Path

from planner_scp.core.errors import ProblemError
from planner_scp.files.yaml_load import parse_assignment
from planner_scp.learning.offline import cli as learning_cli

#: the entry-point group of subcommand plugins: each entry is a function ``register(subparsers)``
PLUGIN_GROUP = "planner_scp.cli"


def _cmd_solve(args: argparse.Namespace) -> int:
    from planner_scp.files.problem_file import load_problem, problem_from_dict
    from planner_scp.files.solution import load_trajectory
    from planner_scp.scp.config import GustoConfig
    from planner_scp.scp.gusto import plan

    problem = load_problem(args.problem)
    if args.num_knots is not None or args.horizon is not None:
        data = problem.to_dict()
        if args.num_knots is not None:
            data["num_knots"] = args.num_knots
        if args.horizon is not None:
            data["horizon_s"] = args.horizon
        problem = problem_from_dict(data)
    config = GustoConfig().with_overrides(dict(args.set or []), field_prefix="--set")
    guess = args.initial_guess
    if guess.endswith(".json") or Path(guess).is_file():  # a solution file: start from its trajectory
        guess = load_trajectory(guess)
    result = plan(problem, config, initial_guess=guess)
    if args.output:
        result.save(args.output)
    print(f"{result.status.value}: {result.message}; cost {result.cost:.6g}, {result.scp_iterations} SCP / "
          f"{result.qp_iterations} QP iterations, {result.solve_time_s:.3f} s "
          f"({result.qp_time_s:.3f} s in OSQP), initial guess {result.initial_guess}")
    return 0 if result.solved else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="planner-scp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    solve = sub.add_parser("solve", help="solve one problem file and write the solution file")
    solve.add_argument("problem", help="problem file (YAML or JSON)")
    solve.add_argument("-o", "--output", help="solution file (JSON) to write")
    solve.add_argument("--initial-guess", default="cold",
                       help="cold | nn | nn_set | auto | geometric | a solution file (JSON) on any grid (default: cold)")
    solve.add_argument("--num-knots", type=int, help="override the problem's N")
    solve.add_argument("--horizon", type=float, help="override the problem's horizon (s)")
    solve.add_argument("--set", action="append", type=parse_assignment, metavar="NAME=VALUE",
                       help="GustoConfig override, e.g. --set max_iterations=10 (repeatable)")
    solve.set_defaults(func=_cmd_solve)
    for register in _registrars():
        register(sub)
    return parser


def _registrars() -> list[Callable]:
    found: list[Callable] = [learning_cli.register]
    for ep in entry_points(group=PLUGIN_GROUP):
        try:
            found.append(ep.load())
        except ImportError:
            continue  # a missing optional dependency only hides the plugin's subcommands
        except Exception as exc:  # noqa: BLE001 - a broken third-party plugin must not break the core CLI
            print(f"planner-scp: ignoring broken subcommand plugin {ep.name}: {exc}", file=sys.stderr)
    return found


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ProblemError as exc:
        print(f"planner-scp: invalid input: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"planner-scp: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
