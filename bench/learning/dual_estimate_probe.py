"""Probe: the first QP of a plan from the network's guess, started from zero, estimated and exact duals.

For a few seeded problems (seed 777) at a given N, builds GuSTO's first subproblem at the ``nn`` guess,
solves it to 1e-7 from zero duals to get its exact multipliers, then counts OSQP's iterations (at the
planner's 1e-4 tolerance) from the guess with: zero duals, ``ConvexSubproblem.estimate_duals`` of the
guess, half of that, the exact multipliers; and from the QP's own solution with its estimated and
exact multipliers. Appends one row per problem to ``bench/learning/dual_estimate_probe.json``.

    PYTHONPATH=. .venv/bin/python bench/learning/dual_estimate_probe.py --num-knots 40 --cases 3
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from planner_scp.gusto import GustoConfig, _linearize
from planner_scp.learning.sampler import sample_problem
from planner_scp.learning.warm_start import nn_guess
from planner_scp.qp import ConvexSubproblem

CASES = [("iss", "TransOnly", 1), ("iss", "Obs_Seen", 1), ("granite", "Trans+RotOnly", 2)]


def probe(env: str, category: str, index: int, num_knots: int) -> dict:
    cfg = GustoConfig()
    problem = sample_problem(env, category, 777, index, num_knots).problem
    guess = nn_guess(problem)
    qp = ConvexSubproblem(problem, _linearize(problem, guess.x, guess.u), cfg.trust_region_init, cfg.penalty_init,
                          cfg.osqp_settings())
    z = qp.variables_from(guess.x, guess.u)
    y_est = qp.estimate_duals(z)
    qp.solver.update_settings(max_iter=100000, eps_abs=1e-7, eps_rel=1e-7)
    qp.solver.warm_start(x=z, y=np.zeros(qp.n_rows))
    exact = qp.solver.solve(raise_error=False)
    z_opt, y_opt = exact.x.copy(), exact.y.copy()
    qp.solver.update_settings(max_iter=20000, eps_abs=cfg.osqp_eps_abs, eps_rel=cfg.osqp_eps_rel)
    starts = {"guess_zero": (z, 0 * y_est), "guess_estimate": (z, y_est), "guess_half_estimate": (z, y_est / 2),
              "guess_exact_duals": (z, y_opt), "optimum_estimate": (z_opt, qp.estimate_duals(z_opt)),
              "optimum_exact": (z_opt, y_opt)}
    row = {"num_knots": num_knots, "env": env, "category": category, "index": index,
           "estimate_relative_error": float(np.linalg.norm(y_est - y_opt) / np.linalg.norm(y_opt))}
    for name, (x0, y0) in starts.items():
        qp.solver.warm_start(x=x0, y=y0)
        row[name] = int(qp.solver.solve(raise_error=False).info.iter)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-knots", type=int, default=40)
    ap.add_argument("--cases", type=int, default=len(CASES))
    ap.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("dual_estimate_probe.json"))
    a = ap.parse_args()
    rows = json.loads(a.output.read_text()) if a.output.exists() else []
    for env, cat, idx in CASES[: a.cases]:
        rows = [r for r in rows if (r["num_knots"], r["env"], r["category"], r["index"]) != (a.num_knots, env, cat, idx)]
        rows.append(probe(env, cat, idx, a.num_knots))
        print(rows[-1], flush=True)
        a.output.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
