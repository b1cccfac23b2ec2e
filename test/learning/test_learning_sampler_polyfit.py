"""Learning pipeline, pure functions: sampler distributions and labels, cubic fit, target units, features."""

from __future__ import annotations

import numpy as np
import pytest

from planner_scp.core.quaternion import angle_between
from planner_scp.learning.offline.sampler import CATEGORIES, sample_problem
from planner_scp.learning.runtime import polyfit
from planner_scp.learning.runtime.features import encode
from planner_scp.learning.runtime.targets import from_normalised, to_normalised


@pytest.mark.parametrize("env_name", ["iss", "granite"])
def test_sampler_labels_and_ranges(env_name):
    from planner_scp.files.environment import load_environment

    env = load_environment(env_name)
    s = env.sampling
    lo, hi = np.asarray(s["workspace"]["min"]), np.asarray(s["workspace"]["max"])
    smin, smax = np.asarray(s["obstacle_size_min"]), np.asarray(s["obstacle_size_max"])
    for cat in CATEGORIES:
        for i in range(25):
            sample = sample_problem(env, cat, 3, i, num_knots=10)
            p = sample.problem
            assert sample.category == cat
            for pos in (p.start.position, p.goal.position):
                assert np.all(pos >= lo - 1e-9) and np.all(pos <= hi + 1e-9)
            assert np.all(p.start.velocity == 0) and np.all(p.start.angular_velocity == 0)
            angle = float(angle_between(p.start.orientation, p.goal.orientation))
            if cat == "TransOnly":
                assert not p.obstacles and angle < 1e-9
            elif cat == "Trans+RotOnly":
                assert not p.obstacles and angle > 1e-6
            else:
                assert len(p.obstacles) == 1
                size = p.obstacles[0].size
                if cat == "Obs_Seen":
                    assert np.all(size >= smin - 1e-9) and np.all(size <= smax + 1e-9)
                for pos in (p.start.position, p.goal.position):  # start and goal never collide
                    assert p.obstacles[0].signed_distance(pos)[0] >= p.safe_distance - 1e-9
            if env.planar:
                assert np.allclose(p.start.orientation[:2], 0) and np.allclose(p.goal.orientation[:2], 0)
                assert p.start.position[2] == pytest.approx(env.plane_z)


def test_sampler_is_reproducible_and_ood_differs():
    a = sample_problem("iss", "Obs_Seen", 7, 11).problem
    b = sample_problem("iss", "Obs_Seen", 7, 11).problem
    assert np.array_equal(a.start.position, b.start.position) and np.array_equal(a.obstacles[0].lo, b.obstacles[0].lo)
    c = sample_problem("iss", "Obs_Seen", 8, 11).problem
    assert not np.array_equal(a.start.position, c.start.position)
    # Obs_OOD: larger than any training box, or placed beyond the training offset
    from planner_scp.files.environment import load_environment

    s = load_environment("iss").sampling
    origin, reach, smax = np.asarray(s["origin"]), s["obstacle_offset_max"], np.asarray(s["obstacle_size_max"])
    outside = 0
    for i in range(60):
        box = sample_problem("iss", "Obs_OOD", 3, i).problem.obstacles[0]
        larger = bool(np.all(box.size >= 1.3 * smax - 1e-9))
        assert larger or np.all(box.size <= smax + 1e-9)  # either family: larger boxes or farther boxes
        outside += larger or np.linalg.norm(box.center - origin) > reach
    assert outside >= 0.9 * 60  # (a few far boxes are clipped back inside the keep-in zone)


def test_harder_sets_put_boxes_on_the_line_and_exist_on_the_iss_only():
    from planner_scp.core.errors import ProblemError
    from planner_scp.files.environment import load_environment
    from planner_scp.learning.offline.sampler import HARD_CATEGORIES

    s = load_environment("iss").sampling
    smin, smax = np.asarray(s["obstacle_size_min"]), np.asarray(s["obstacle_size_max"])
    for cat, n_boxes in zip(HARD_CATEGORIES, (1, 2, 3, 1), strict=True):
        for i in range(8):
            p = sample_problem("iss", cat, 5, i, num_knots=10).problem
            again = sample_problem("iss", cat, 5, i, num_knots=10).problem
            assert np.array_equal(p.start.position, again.start.position)
            assert len(p.obstacles) == n_boxes and np.linalg.norm(p.goal.position - p.start.position) >= 1.0
            assert all(np.all(b.size >= smin - 1e-9) and np.all(b.size <= smax + 1e-9) for b in p.obstacles)
            # the first box is centred on the straight line (within its 5 cm offset, 4.5 sigma per axis)
            a, b, c = p.start.position, p.goal.position, p.obstacles[0].center
            t = float(np.dot(c - a, b - a) / np.dot(b - a, b - a))
            assert 0.2 < t < 0.8 and np.linalg.norm(a + t * (b - a) - c) < 0.4
            if cat == "Long":
                assert p.start.position[1] <= -8.4 and p.goal.position[1] >= -3.6
    with pytest.raises(ProblemError) as err:
        sample_problem("granite", "Obs_2", 5, 0)
    assert err.value.field == "category"


def test_attitudes_uniform_over_so3():
    qs = np.array([sample_problem("iss", "Trans+RotOnly", 5, i, num_knots=10).problem.goal.orientation
                   for i in range(400)])
    # uniform on SO(3) (antipodal-symmetric law on S^3): E[q q^T] = I / 4
    second = qs.T @ qs / len(qs)
    assert np.allclose(second, np.eye(4) / 4, atol=0.05)


def test_polyfit_round_trip_any_grid():
    rng = np.random.default_rng(0)
    coeffs = rng.normal(size=(3, polyfit.NUM_COEFFICIENTS))
    for n in (5, 17, 800):
        x, u = polyfit.evaluate(coeffs, n)
        assert x.shape == (3, n + 1, 13) and u.shape == (3, n, 6)
        assert np.allclose(polyfit.fit(x, u), coeffs, atol=1e-8)
    # evaluate_at agrees with evaluate on the knots
    x, _ = polyfit.evaluate(coeffs[0], 9)
    assert np.allclose(polyfit.evaluate_at(coeffs[0], polyfit.state_tau(9))[:, :13], x)


def test_target_units_round_trip():
    rng = np.random.default_rng(1)
    x, u = rng.normal(size=(2, 11, 13)), rng.normal(size=(2, 10, 6))
    args = (rng.normal(size=(2, 3)), np.array([1.0, -1.0]), np.array([20.0, 35.5]), np.array([9.6, 19.0]),
            np.abs(rng.normal(size=(2, 3))) + 0.1)
    xn, un = to_normalised(x, u, *args)
    x2, u2 = from_normalised(xn, un, *args)
    assert np.allclose(x, x2) and np.allclose(u, u2)


def test_features_layout_and_sentinel():
    p = sample_problem("iss", "Trans+RotOnly", 1, 0).problem
    f, sign = encode(p)
    assert f.shape == (20,) and sign in (1.0, -1.0)
    assert f[6] >= 0 and np.dot(f[3:7], f[10:14]) >= 0
    assert np.allclose(f[17:20], 0) and np.allclose(f[14:17], p.environment.sampling["origin"])
    q = sample_problem("iss", "Obs_Seen", 1, 0).problem
    g, _ = encode(q)
    assert np.allclose(g[14:17], q.obstacles[0].center) and np.allclose(g[17:20], q.obstacles[0].size)
