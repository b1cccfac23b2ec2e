"""The detour prior (planner_scp.learning.runtime.targets): the analytic part of the MLP's prediction goes
around the box that blocks the straight line, on the side away from the box's offset, rest to rest."""

from __future__ import annotations

import numpy as np

from planner_scp.learning.runtime.polyfit import evaluate
from planner_scp.learning.runtime.targets import DETOUR, DETOUR_CLEARANCE, REST_TO_REST, detour_peak, prior_coefficients

IDENTITY = [0.0, 0.0, 0.0, 1.0]


def features(start, goal, centre, size):
    return np.array([*start, *IDENTITY, *goal, *IDENTITY, *centre, *size], float)


def test_no_box_or_a_clear_line_leaves_the_rest_to_rest_guess():
    free = features([0, 0, 0], [2, 0, 0], [0, 0, 0], [0, 0, 0])  # the no-obstacle sentinel
    aside = features([0, 0, 0], [2, 0, 0], [1, 2, 0], [0.3, 0.3, 0.3])  # 2 m off the line
    for f in (free, aside):
        assert np.all(detour_peak(f) == 0.0)
        assert np.array_equal(prior_coefficients(f, DETOUR), prior_coefficients(f, REST_TO_REST))


def test_the_detour_goes_away_from_the_offset_and_clears_the_inflated_box():
    f = features([0, 0, 0], [2, 0, 0], [1.0, 0.05, 0.0], [0.3, 0.3, 0.3])  # centre 5 cm to +y of the line
    peak = detour_peak(f)
    assert peak[1] < 0 and peak[0] == 0 and peak[2] == 0
    assert np.isclose(-peak[1], 0.15 + DETOUR_CLEARANCE - 0.05)  # the nearest point leaves the inflated box
    x, u = evaluate(prior_coefficients(f, DETOUR), 40)
    assert np.allclose(x[[0, -1], 3:6], 0.0)  # rest to rest: the hump's velocity vanishes at both ends
    assert np.allclose(u[:, 0:3].mean(axis=0), 0.0, atol=1e-2)  # and its force integrates to no net impulse
    assert np.allclose(x[0, 0:3], 0.0) and np.allclose(x[-1, 0:3], [2.0, 0.0, 0.0])
    assert x[20, 1] < -0.5 * (0.15 + DETOUR_CLEARANCE)  # at mid-horizon it is beside the box


def test_a_level_line_through_the_centre_detours_sideways_not_along_it_nor_vertically():
    f = features([0, 0, 1], [0, 3, 1], [0, 1.5, 1], [0.3, 0.3, 0.3])
    peak = detour_peak(f)
    assert peak[1] == 0 and peak[2] == 0 and abs(peak[0]) > 0.15 + DETOUR_CLEARANCE - 1e-9


def test_batched_rows_equal_single_rows():
    rows = np.stack([features([0, 0, 0], [2, 0, 0], [1.0, 0.05, 0.0], [0.3, 0.3, 0.3]),
                     features([0, 0, 0], [2, 0, 0], [0, 0, 0], [0, 0, 0]),
                     features([0, 0, 1], [0, 3, 1], [0, 1.5, 1], [0.3, 0.3, 0.3])])
    assert np.allclose(prior_coefficients(rows, DETOUR), np.stack([prior_coefficients(r, DETOUR) for r in rows]))
