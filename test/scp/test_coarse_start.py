"""The coarse start (GustoConfig.coarse_start): a guess with a long run of knots inside a keep-out is first
solved on a grid ten times coarser, whose solution starts the plan; its iterations count as the plan's."""

from __future__ import annotations

import pytest
from conftest import make_problem

from planner_scp.core.errors import ProblemError
from planner_scp.core.feasibility import check
from planner_scp.core.quaternion import from_axis_angle
from planner_scp.scp.config import GustoConfig
from planner_scp.scp.gusto import plan

BOX = ([10.7, -7.2, 4.6], [11.1, -6.8, 5.1])  # across the straight line of the moves below


def _through_box(iss, num_knots: int):
    return make_problem(iss, [10.9, -8.0, 4.85], [10.9, -6.0, 4.85], q1=from_axis_angle([0, 0, 1], 1.0),
                        obstacles=[BOX], num_knots=num_knots)


def test_a_cold_line_through_a_box_is_solved_coarse_first_and_converges_to_the_same_plan(iss):
    problem = _through_box(iss, 400)
    seen = []
    res = plan(problem, GustoConfig(), "cold", callback=seen.append)
    assert res.solved and check(problem, res.trajectory).feasible
    assert res.coarse_knots == 40 and res.trajectory.num_knots == 400
    coarse = [h for h in res.history if h.coarse]
    assert coarse and res.history[:len(coarse)] == coarse  # the coarse start's iterations come first
    assert [h.iteration for h in res.history] == list(range(1, len(res.history) + 1))  # numbered on
    assert [(r.iteration, r.coarse) for r in seen] == [(h.iteration, h.coarse) for h in res.history]
    assert res.scp_iterations == len(res.history) <= GustoConfig().max_iterations
    assert res.qp_iterations == sum(h.qp_iterations for h in res.history)
    assert "coarse start on 40 knots: solved" in res.message
    assert res.to_dict()["coarse_knots"] == 40

    plain = plan(problem, GustoConfig(coarse_start=False), "cold")
    assert plain.solved and plain.coarse_knots == 0 and not any(h.coarse for h in plain.history)
    assert res.cost == pytest.approx(plain.cost, rel=1e-3)
    # the plan's own QPs begin from the coarse path around the box, not from the line through it
    assert len(res.history) - len(coarse) < plain.scp_iterations


def test_the_iteration_limit_is_the_plans_across_both_grids(iss):
    problem = _through_box(iss, 400)
    res = plan(problem, GustoConfig(max_iterations=4), "cold")
    assert res.coarse_knots == 40 and res.scp_iterations <= 4
    assert sum(h.coarse for h in res.history) <= 2  # the coarse start has half of them
    assert plan(problem, GustoConfig(max_iterations=1), "cold").coarse_knots == 0  # nothing to share


def test_no_coarse_start_for_a_guess_clear_of_the_keep_outs_a_short_run_inside_or_a_grid_already_coarse(iss):
    clear = make_problem(iss, [10.9, -8.0, 4.85], [11.2, -6.8, 5.0], obstacles=[([10.2, -7.6, 4.6], [10.4, -7.2, 5.1])],
                         num_knots=400)
    assert plan(clear, GustoConfig(), "cold").coarse_knots == 0
    through = _through_box(iss, 400)  # about half of the line's 400 knots are inside the inflated box
    assert plan(through, GustoConfig(coarse_min_inside=300), "cold").coarse_knots == 0
    small = _through_box(iss, 300)  # 30 coarse knots, under coarse_min_knots; about 150 knots inside
    assert plan(small, GustoConfig(), "cold").coarse_knots == 0
    assert plan(small, GustoConfig(coarse_min_knots=30), "cold").coarse_knots == 30


def test_a_plan_cancelled_in_its_coarse_start_stops_there(iss):
    problem = _through_box(iss, 400)
    seen = []
    res = plan(problem, GustoConfig(), "cold", callback=seen.append, should_stop=lambda: len(seen) >= 2)
    assert res.status.value == "cancelled" and res.coarse_knots == 40
    assert len(seen) == 2 and all(r.coarse for r in seen)  # nothing ran on the plan's grid
    assert res.trajectory.num_knots == 400 and res.cost == pytest.approx(float((res.trajectory.u ** 2).sum() * problem.dt))
    assert res.violations  # the trajectory it returns was checked


def test_a_time_limit_spent_in_the_coarse_start_ends_the_plan_there(iss):
    problem = _through_box(iss, 400)
    res = plan(problem, GustoConfig(time_limit_s=1e-9), "cold")  # spent before any iteration, on any machine
    assert res.status.value == "max_iterations" and "reached in the coarse start" in res.message
    assert res.coarse_knots == 40 and not any(not h.coarse for h in res.history)
    assert res.trajectory.num_knots == 400 and res.violations


@pytest.mark.parametrize("field, value", [("coarse_factor", 1), ("coarse_min_knots", 1), ("coarse_min_inside", 0)])
def test_coarse_settings_are_checked(field, value):
    with pytest.raises(ProblemError, match=field):
        GustoConfig(**{field: value})
