"""``planner-scp dataset | train | evaluate | ood-fit``: the learning pipeline's subcommands.

``planner_scp.cli`` calls :func:`register`; the heavy modules (torch, joblib, dask) load only when a
subcommand runs.

Reproduce the shipped model and the committed figures::

    planner-scp dataset datasets/train-n40                       # ~13,000 cold solves, all cores
    planner-scp train datasets/train-n40 -o planner_scp/models/default
    planner-scp evaluate -o bench/learning/n40 --num-knots 40 --per-category 100 \
        --category TransOnly --category Trans+RotOnly --category Obs_Seen --category Obs_OOD
    planner-scp evaluate -o bench/learning/n800 --num-knots 800 --per-category 10 --shard-size 1 \
        --category TransOnly --category Trans+RotOnly --category Obs_Seen --category Obs_OOD \
        --no-ablations --no-diagnostics --no-set-model

The obstacle-set model (``nn_set``; docs/benchmarks.md compares it with the MLP)::

    planner-scp dataset datasets/multi-n40 --plan iss:Obs_Multi=1200 --plan granite:Obs_Multi=300
    planner-scp dataset datasets/multi-n40-s2 --plan iss:Obs_Multi=1500 --seed 2
    planner-scp dataset datasets/multi-n40-s3 --plan iss:Obs_Multi=1500 --seed 3
    planner-scp train datasets/train-n40 datasets/multi-n40 datasets/multi-n40-s2 datasets/multi-n40-s3 \
        --architecture set --weight-decay 1e-3 --epochs 150 --patience 25 -o planner_scp/models/obstacle_set
"""

from __future__ import annotations

import argparse
import json
import sys

from planner_scp.files.yaml_load import parse_assignment
from planner_scp.learning.offline import ood_fit


def _plan_entry(text: str) -> tuple[str, str, int]:
    """``env:category=count`` -> tuple (e.g. ``iss:Obs_Seen=5000``)."""
    try:
        env, rest = text.split(":", 1)
        category, count = rest.split("=", 1)
        return env.strip(), category.strip(), int(count)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ENV:CATEGORY=COUNT, got '{text}'") from None


def _cmd_dataset(args: argparse.Namespace) -> int:
    from planner_scp.learning.offline import dataset as ds

    plan = tuple(args.plan) if args.plan else ds.PAPER_PLAN
    if args.scale != 1.0:
        plan = tuple((e, c, max(1, round(n * args.scale))) for e, c, n in plan)
    spec = ds.DatasetSpec(plan=plan, seed=args.seed, num_knots=args.num_knots, shard_size=args.shard_size,
                          solver=dict(args.set or []))
    report = ds.generate(args.directory, spec, jobs=args.jobs, scheduler=args.scheduler, progress=not args.quiet)
    data = ds.load(args.directory, solved_only=False)
    print(f"{report.shards_written} shards written, {report.shards_skipped} already there; "
          f"{len(data)} problems in {args.directory}, {int((data['status'] == 'solved').sum())} solved, "
          f"{report.elapsed_s:.0f} s")
    print(json.dumps(ds.summary(data), indent=1))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from planner_scp.learning.offline.train import TrainConfig, train

    config = TrainConfig(seed=args.seed, epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.lr,
                         patience=args.patience, weight_decay=args.weight_decay, prior=not args.no_prior,
                         relative_inputs=args.relative_inputs, architecture=args.architecture,
                         set_width=args.set_width, set_layers=args.set_layers, set_heads=args.set_heads,
                         threads=args.threads)
    result = train(args.datasets, args.output, config, progress=not args.quiet)
    print(json.dumps(result.metrics, indent=1))
    return 0


#: exit status of an evaluation whose rows beat the oracle (its files are written)
EVALUATION_ERROR = 3


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from planner_scp.learning.offline.evaluate import EvalConfig, evaluate
    config = EvalConfig(environments=tuple(args.env or ("iss", "granite")),
                        categories=tuple(args.category or EvalConfig.categories),
                        per_category=args.per_category,
                        seed=args.seed, num_knots=args.num_knots, model=args.model, solver=dict(args.set or []),
                        oracle=not args.no_oracle, fit_oracle=not args.no_diagnostics,
                        prior_baseline=not args.no_diagnostics, ablations=not args.no_ablations,
                        auto=not args.no_auto, set_model=not args.no_set_model, shard_size=args.shard_size)
    report = evaluate(args.output, config, jobs=args.jobs, scheduler=args.scheduler, progress=not args.quiet,
                      report_only=args.report_only)
    print(report.markdown)
    violations = report.summary.get("oracle_check") or []
    if violations:  # the rows and the report are written; the run itself is not to be trusted
        rows = "; ".join(f"{v['group']} {v['method']}" for v in violations)
        print(f"planner-scp evaluate: evaluation error: rows beat the oracle ({rows}): the measuring path loses "
              f"information (rows and report kept in {args.output})", file=sys.stderr)
        return EVALUATION_ERROR
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``dataset``, ``train``, ``evaluate`` and ``ood-fit`` to the ``planner-scp`` parser."""
    from planner_scp.learning.offline.sampler import CATEGORIES, HARD_CATEGORIES

    p = subparsers.add_parser("dataset", help="sample and solve training problems into npz shards (resumable)",
                              description="Sample problems, solve them cold with GuSTO and write atomic npz shards "
                                          "plus manifest.json; rerun the same command to resume after a kill.")
    p.add_argument("directory", help="output directory (created; an existing one is resumed)")
    p.add_argument("--plan", action="append", type=_plan_entry, metavar="ENV:CATEGORY=COUNT",
                   help="problems to generate (repeatable; default: the paper's 11,000 ISS + 2,000 granite)")
    p.add_argument("--scale", type=float, default=1.0, help="multiply every count (e.g. 0.01 for a smoke run)")
    p.add_argument("--seed", type=int, default=1, help="sampler seed (the evaluation uses another; default 1)")
    p.add_argument("--num-knots", type=int, default=40, help="N of the solves (default 40)")
    p.add_argument("--shard-size", type=int, default=50, help="problems per shard (default 50)")
    p.add_argument("--jobs", type=int, default=-1, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (replaces local workers)")
    p.add_argument("--set", action="append", type=parse_assignment, metavar="NAME=VALUE", help="GustoConfig override")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_dataset)

    t = subparsers.add_parser("train", help="fit cubic targets and train the warm-start MLP",
                              description="Train the 20-256-512-256-76 MLP on solved problems; writes PREFIX.pt "
                                          "(state_dict) and PREFIX.json (normalisation, layout, metrics).")
    t.add_argument("datasets", nargs="+", help="dataset directories")
    t.add_argument("-o", "--output", required=True, help="output prefix, e.g. planner_scp/models/default")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--epochs", type=int, default=600, help="most epochs (early stopping ends sooner)")
    t.add_argument("--batch-size", type=int, default=128)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--patience", type=int, default=60, help="epochs without validation gain before stopping")
    t.add_argument("--weight-decay", type=float, default=0.0)
    t.add_argument("--no-prior", action="store_true",
                   help="learn the coefficients themselves, not the residual from the analytic rest-to-rest guess")
    t.add_argument("--relative-inputs", action="store_true",
                   help="give the network goal and obstacle positions relative to the start (default: as encoded)")
    t.add_argument("--architecture", choices=("mlp", "set"), default="mlp",
                   help="mlp: the paper's 20-input MLP (one obstacle); set: attention over every obstacle "
                        "(planner_scp.learning.runtime.set_model); default mlp")
    t.add_argument("--set-width", type=int, default=64, help="set model: embedding width (default 64)")
    t.add_argument("--set-layers", type=int, default=1, help="set model: self-attention rounds (default 1)")
    t.add_argument("--set-heads", type=int, default=4, help="set model: attention heads (default 4)")
    t.add_argument("--threads", type=int, default=0, help="torch threads for training (default 0: torch's choice)")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=_cmd_train)

    e = subparsers.add_parser("evaluate", help="paired cold vs warm (vs oracle) evaluation: the paper's Table I",
                              description="Solve a held-out seeded test set cold, warm and from its own solution; "
                                          "write results.json, per-instance rows and table.md. Resumable.")
    e.add_argument("-o", "--output", required=True, help="output directory (e.g. bench/learning/n40)")
    e.add_argument("--env", action="append", default=None, help="environment (repeatable; default iss and granite)")
    e.add_argument("--category", action="append", default=None, choices=CATEGORIES + HARD_CATEGORIES,
                   help="category (repeatable; default the four of the paper and, on the ISS, issue 6's harder "
                        "sets Obs_Line, Obs_2, Obs_3, Long)")
    e.add_argument("--per-category", type=int, default=100, help="problems per category and environment")
    e.add_argument("--seed", type=int, default=1000, help="test-set seed (training used 1)")
    e.add_argument("--num-knots", type=int, default=40)
    e.add_argument("--model", default=None, help="model prefix or .pt (default: the shipped model)")
    e.add_argument("--no-oracle", action="store_true", help="skip the oracle row")
    e.add_argument("--no-ablations", action="store_true",
                   help="skip the cold_flight (zero duals) and warm_primal (no dual estimate of the guess) rows")
    e.add_argument("--no-diagnostics", action="store_true",
                   help="skip the 'fit' (cubic fit of the solution) and 'prior' (analytic guess) rows")
    e.add_argument("--no-auto", action="store_true", help="skip the auto row (issue 6's candidate selection)")
    e.add_argument("--no-set-model", action="store_true", help="skip the nn_set row (the obstacle-set model)")
    e.add_argument("--shard-size", type=int, default=5, help="problems per resumable row file (default 5)")
    e.add_argument("--report-only", action="store_true", help="solve nothing; rebuild the tables from the rows on disk")
    e.add_argument("--jobs", type=int, default=-1)
    e.add_argument("--scheduler", help="Dask scheduler address (tcp://...)")
    e.add_argument("--set", action="append", type=parse_assignment, metavar="NAME=VALUE", help="GustoConfig override")
    e.add_argument("--quiet", action="store_true")
    e.set_defaults(func=_cmd_evaluate)
    ood_fit.register(subparsers)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m planner_scp.learning.offline.cli``), same as ``planner-scp``."""
    parser = argparse.ArgumentParser(prog="planner-scp-learning")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

