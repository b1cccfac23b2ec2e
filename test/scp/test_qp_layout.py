"""The subproblem's layout: one immutable pattern per (N, obstacle count), shared; its stored constants."""

from __future__ import annotations

import numpy as np
import pytest

from planner_scp.core.polytopes import BALL_DIRECTIONS, BALL_INSCRIBED, inscribed_factor
from planner_scp.guesses.cold import cold_guess
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.linearization import linearize
from planner_scp.scp.qp.layout import layout_for
from planner_scp.scp.qp.subproblem import ConvexSubproblem


def test_the_stored_inscribed_factor_is_the_monte_carlo_estimate():
    assert BALL_INSCRIBED == inscribed_factor(BALL_DIRECTIONS)  # bit for bit: the plans depend on it
    assert 0.8 < BALL_INSCRIBED < 0.9


def _subproblem(problem):
    guess = cold_guess(problem)
    cfg = GustoConfig()
    return ConvexSubproblem(problem, linearize(problem, guess.x, guess.u), cfg.trust_region_init,
                            cfg.penalty_init, cfg.osqp_settings())


def test_plans_of_equal_shape_share_one_read_only_layout_and_own_their_values(iss_obstacle, iss_translation):
    a, b = _subproblem(iss_obstacle), _subproblem(iss_obstacle)
    assert a.layout is b.layout is layout_for(iss_obstacle.num_knots, 1)
    assert a.values.vals is not b.values.vals and np.array_equal(a.values.vals, b.values.vals)
    with pytest.raises(ValueError):
        a.layout.perm[0] = 0
    c = _subproblem(iss_translation)  # same N, no obstacle: another layout, without keep-out rows
    assert c.layout is not a.layout and "obs" not in c.layout.row_blocks and "obs" in a.layout.row_blocks
    assert a.layout.n_rows == c.layout.n_rows + 2 * iss_obstacle.num_knots  # a keep-out row and a slack bound per knot
    matrix = a.matrix()
    assert matrix.shape == (a.layout.n_rows, a.layout.nz) and matrix.nnz == a.layout.nnz
