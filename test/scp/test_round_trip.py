"""A problem re-solved from its own solution converges at once (issue 19's round trip), at N = 40, 100 and
800, in every category; and GuSTO converges at the flight's N = 800 (issue 21).

The N = 800 solutions are stored (test/data/round_trip, written by a cold plan of the same sampled
problem), so the suite does not spend its minutes solving them cold; at N = 40 and 100 the cold plan runs
here. The bar: at most 2 SCP iterations and at most max(10 % of the cold plan's QP iterations, 150).
"""

from pathlib import Path

import numpy as np
import pytest

from planner_scp.core.trajectory import Trajectory
from planner_scp.learning.offline.sampler import CATEGORIES, sample_problem
from planner_scp.scp.gusto import plan

DATA = Path(__file__).resolve().parents[1] / "data" / "round_trip"
SEED = 4242


def _slug(category: str) -> str:
    return category.replace("+", "_").lower()


def _assert_round_trip(problem, solution: Trajectory, cold_qp: int, cold_cost: float) -> None:
    again = plan(problem, initial_guess=solution)
    assert again.solved, again.message
    assert again.scp_iterations <= 2
    assert again.qp_iterations <= max(0.1 * cold_qp, 150)
    assert abs(again.cost - cold_cost) <= 0.01 * cold_cost


@pytest.mark.parametrize("category", CATEGORIES)
@pytest.mark.parametrize("num_knots", [40, 100])
def test_round_trip_at_coarse_grids(category, num_knots):
    problem = sample_problem("iss", category, SEED, 0, num_knots).problem
    cold = plan(problem)
    assert cold.solved, cold.message
    _assert_round_trip(problem, cold.trajectory, cold.qp_iterations, cold.cost)


@pytest.mark.parametrize("category", CATEGORIES)
def test_round_trip_at_the_flight_grid(category):
    problem = sample_problem("iss", category, SEED, 0, 800).problem
    stored = np.load(DATA / f"iss_{_slug(category)}_n800.npz")
    solution = Trajectory(t=stored["t"], x=stored["x"], u=stored["u"])
    assert np.allclose(solution.t, problem.times)  # the stored solution belongs to this problem
    _assert_round_trip(problem, solution, int(stored["cold_qp_iterations"]), float(stored["cost"]))


@pytest.mark.parametrize("category", ["TransOnly", "Trans+RotOnly", "Obs_OOD"])
def test_cold_plans_converge_at_the_flight_grid(category):
    """GuSTO from the flight's cold start at N = 800 converges (not at the SCP cap) to the stored optimum."""
    problem = sample_problem("iss", category, SEED, 0, 800).problem
    stored = np.load(DATA / f"iss_{_slug(category)}_n800.npz")
    cold = plan(problem)
    assert cold.solved and cold.scp_iterations < 20, cold.message
    assert abs(cold.cost - float(stored["cost"])) <= 0.01 * float(stored["cost"])
