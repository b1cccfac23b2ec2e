"""GuSTO's guard against 2-cycles of inexact QP solutions (gusto._is_two_cycle, GustoConfig.osqp_eps_min)."""

import numpy as np

from planner_scp.core.result import PlanStatus
from planner_scp.guesses.geometric import pushed_guess
from planner_scp.learning.offline.sampler import sample_problem
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import _is_two_cycle, plan


def test_two_cycle_is_a_small_step_back_to_the_iterate_before_last():
    xs = np.ones(3)
    a, b = np.zeros((4, 3)), np.full((4, 3), 0.002)  # the iterate before last, the last one
    assert _is_two_cycle(a + 1e-5, a, xs, step=0.002)  # from b back where it was two iterations ago
    assert not _is_two_cycle(2 * b, a, xs, step=0.002)  # still moving on
    assert not _is_two_cycle(a, a, xs, step=0.5)  # a large step is not a tolerance problem


def test_a_plan_that_cycles_on_inexact_qps_converges_once_the_tolerance_tightens():
    """Validation ISS Long #1 (seed 2000, N = 40) from the pushed path, with subproblems solved only to
    OSQP eps 1e-3 without polishing or Newton starts: the accepted iterates alternate until the SCP cap;
    dividing eps by 10 on the cycle converges in a few iterations. (The default solver's Newton starts
    solve the subproblems exactly, so it no longer cycles there.)"""
    problem = sample_problem("iss", "Long", 2000, 1, 40).problem
    guess = pushed_guess(problem)
    assert guess is not None
    inexact = {"newton_restart": False, "equality_start": False, "osqp_polish": False, "osqp_eps_abs": 1e-3,
                   "osqp_eps_rel": 1e-3}
    never = plan(problem, GustoConfig(osqp_eps_min=1e-3, **inexact), initial_guess=guess)  # eps_min = eps: off
    guarded = plan(problem, GustoConfig(**inexact), initial_guess=guess)
    assert never.status is PlanStatus.MAX_ITERATIONS and never.scp_iterations == 20
    assert guarded.status is PlanStatus.SOLVED and guarded.scp_iterations < 10
    assert guarded.qp_iterations < never.qp_iterations
