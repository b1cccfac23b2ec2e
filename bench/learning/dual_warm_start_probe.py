"""Probe: how much of a plan's QP work a *primal-only* warm start can ever remove (evidence for the solver).

GuSTO's first QP is warm-started with the guess's states and controls and zero duals
(``ConvexSubproblem.warm_start_from``; the solver's own dual warm start, added since, is switched
off here so that the probe measures what it did then). This probe solves seeded problems cold, then again from
their own converged solution (the evaluation's oracle row) with zero duals, and once more with
the duals of the cold run's last QP as well. It patches the solver *in this process only* (it
records OSQP's last ``y`` and passes it to ``warm_start``); the package is not changed.

    PYTHONPATH=. .venv/bin/python bench/learning/dual_warm_start_probe.py [--num-knots 40] [--per-category 5]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import osqp

import planner_scp.qp as qpm
from planner_scp.gusto import GustoConfig, plan
from planner_scp.learning.sampler import sample_problem

_last_y: dict[int, np.ndarray] = {}
_inject: dict[str, np.ndarray] = {}
_solve, _warm = osqp.OSQP.solve, qpm.ConvexSubproblem.warm_start_from


def _recording_solve(self, *args, **kwargs):
    res = _solve(self, *args, **kwargs)
    if res.y is not None:
        _last_y[0] = np.array(res.y)
    return res


def _warm_with_duals(self, x, u, estimate_duals=False, equality_start=False):
    _warm(self, x, u, estimate_duals=False)
    y = _inject.get("y")
    if y is not None and y.shape == (self.n_rows,):
        self.solver.warm_start(x=self.variables_from(x, u), y=y)
    return False  # as warm_start_from: no equality start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-knots", type=int, default=40)
    parser.add_argument("--per-category", type=int, default=5)
    parser.add_argument("-o", "--output", default=str(Path(__file__).with_name("dual_probe.json")))
    args = parser.parse_args()
    osqp.OSQP.solve = _recording_solve
    qpm.ConvexSubproblem.warm_start_from = _warm_with_duals
    config = GustoConfig(dual_warm_start=False, dual_restart=False)  # the solver this probe was written for
    rows = []
    for env in ("iss", "granite"):
        for cat in ("TransOnly", "Trans+RotOnly", "Obs_Seen"):
            for i in range(args.per_category):
                p = sample_problem(env, cat, 4242, i, args.num_knots).problem
                _inject.clear()
                cold = plan(p, config)
                y = _last_y.get(0)
                primal = plan(p, config, initial_guess=cold.trajectory)
                _inject["y"] = y
                dual = plan(p, config, initial_guess=cold.trajectory)
                _inject.clear()
                rows.append({"environment": env, "category": cat, "index": i, "cold": cold.qp_iterations,
                             "oracle_primal": primal.qp_iterations,
                             "oracle_primal_first_qp": primal.history[0].qp_iterations if primal.history else 0,
                             "oracle_primal_dual": dual.qp_iterations, "status": [cold.status.value,
                                                                                   primal.status.value,
                                                                                   dual.status.value]})
                print(rows[-1], flush=True)
    summary = {}
    for key in sorted({(r["environment"], r["category"]) for r in rows}):
        sel = [r for r in rows if (r["environment"], r["category"]) == key]
        summary["/".join(key)] = {k: float(np.mean([r[k] for r in sel])) for k in
                                  ("cold", "oracle_primal", "oracle_primal_first_qp", "oracle_primal_dual")}
    out = {"num_knots": args.num_knots, "solver": config.to_dict(), "summary": summary, "rows": rows}
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
