"""Dynamics, Jacobians and the RK4 discretisation."""

import numpy as np
import pytest

from planner_scp.core import dynamics as dyn
from planner_scp.core.dynamics import AD_PATTERN, BD_PATTERN


def _random_state(rng):
    x = rng.normal(size=13)
    x[6:10] /= np.linalg.norm(x[6:10])
    x[10:13] *= 0.2
    return x, rng.normal(size=6) * 0.1


def _fd(fun, z, eps=1e-6):
    return np.stack([(fun(z + eps * e) - fun(z - eps * e)) / (2 * eps) for e in np.eye(z.size)], axis=1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_continuous_jacobians_match_finite_differences(iss, seed):
    x, u = _random_state(np.random.default_rng(seed))
    A, B = dyn.continuous_jacobians(x, u, iss.robot)
    assert np.allclose(A, _fd(lambda z: dyn.continuous(z, u, iss.robot), x), atol=1e-7)
    assert np.allclose(B, _fd(lambda z: dyn.continuous(x, z, iss.robot), u), atol=1e-7)


@pytest.mark.parametrize("dt", [0.05, 0.5, 2.0])
def test_discrete_jacobians_match_finite_differences(granite, dt):
    x, u = _random_state(np.random.default_rng(3))
    psi, Ad, Bd = dyn.discretize(x[None], u[None], dt, granite.robot)
    assert np.allclose(psi[0], dyn.rk4_step(x, u, dt, granite.robot))
    assert np.allclose(Ad[0], _fd(lambda z: dyn.rk4_step(z, u, dt, granite.robot), x), atol=1e-7)
    assert np.allclose(Bd[0], _fd(lambda z: dyn.rk4_step(x, z, dt, granite.robot), u), atol=1e-7)


def test_sparsity_pattern_covers_every_structural_nonzero(iss):
    """The QP's fixed pattern must hold every entry the discrete Jacobians can ever fill."""
    rng = np.random.default_rng(4)
    xs = np.stack([_random_state(rng)[0] for _ in range(20)])
    us = rng.normal(size=(20, 6))
    _, Ad, Bd = dyn.discretize(xs, us, 0.7, iss.robot)
    mask_a = np.zeros((13, 13), bool)
    mask_a[AD_PATTERN] = True
    mask_b = np.zeros((13, 6), bool)
    mask_b[BD_PATTERN] = True
    assert np.all(Ad[:, ~mask_a] == 0.0)
    assert np.all(Bd[:, ~mask_b] == 0.0)
    assert np.all(np.abs(Ad[:, mask_a]).max(axis=0) > 0)  # no dead pattern entries either


def test_discretisation_residual_shrinks_with_dt(iss):
    """One RK4 step against a fine integration: fourth order, so halving dt cuts the error ~16x."""
    x = np.array([11.0, -7.0, 5.0, 0.05, -0.02, 0.01, 0.1, 0.2, -0.3, 0.9, 0.12, -0.08, 0.15])
    x[6:10] /= np.linalg.norm(x[6:10])
    u = np.array([0.05, -0.03, 0.02, 0.01, -0.005, 0.008])
    errors = []
    for dt in (2.0, 1.0, 0.5, 0.25):
        coarse = dyn.rk4_step(x, u, dt, iss.robot)
        fine = dyn.rollout(x, u[None], dt, iss.robot, substeps=512)[-1]
        errors.append(np.linalg.norm(coarse - fine))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(np.diff(errors) < 0)
    assert np.all(ratios > 10), ratios


def test_translation_is_exact_double_integrator(iss):
    x = np.zeros(13)
    x[9] = 1.0
    x[3:6] = [0.1, 0.0, -0.05]
    u = np.array([0.2, -0.1, 0.05, 0, 0, 0])
    dt, m = 3.0, iss.robot.mass
    nxt = dyn.rk4_step(x, u, dt, iss.robot)
    assert np.allclose(nxt[0:3], x[3:6] * dt + 0.5 * u[:3] / m * dt**2)
    assert np.allclose(nxt[3:6], x[3:6] + u[:3] / m * dt)


def test_quaternion_kinematics_preserve_norm_and_match_axis_rotation(iss):
    w = np.array([0.0, 0.0, 0.1])
    x = np.zeros(13)
    x[9] = 1.0
    x[10:13] = w
    out = dyn.rollout(x, np.zeros((10, 6)), 1.0, iss.robot, substeps=10)
    q = out[-1, 6:10]
    assert abs(np.linalg.norm(q) - 1) < 1e-8
    assert np.allclose(q, [0, 0, np.sin(0.5), np.cos(0.5)], atol=1e-8)  # 1 rad about z in 10 s
