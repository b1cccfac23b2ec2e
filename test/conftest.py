"""Shared fixtures: environments and a few hand-made problems (ROS-free); the ``ros`` marker's rule.

Tests are grouped by the layer they exercise (core, files, guesses, scp, learning, ros, choreographer,
system, cli, architecture). Tests that need the ROS 2 wheels carry the ``ros`` marker (setup.cfg):
``pytest -m "not ros"`` runs the rest. Where rclpy is not installed, modules marked ``ros`` as a whole
(``pytestmark = pytest.mark.ros``) are not even imported.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")

from planner_scp.core.problem import Box, PlanProblem, State
from planner_scp.core.quaternion import from_axis_angle
from planner_scp.files.environment import load_environment
from planner_scp.ros.env import configure_loopback, reserve_domain_id

#: Every ROS participant the tests start, in this process or a child, is on a private domain with the
#: loopback-only profile, chosen here explicitly (never domain 0, never a network interface); tests that
#: need a domain of their own reserve one (ros_helpers, reserve_domain_id).
SESSION_DOMAIN = reserve_domain_id()
configure_loopback(SESSION_DOMAIN.domain_id)

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
ROS_MODULE_MARK = "pytestmark = pytest.mark.ros"


@functools.cache
def _have_rclpy() -> bool:
    try:
        return importlib.util.find_spec("rclpy") is not None
    except ImportError:
        return False


def pytest_ignore_collect(collection_path: Path, config) -> bool | None:
    """Without rclpy, skip collecting the modules that are ROS tests as a whole (they import it)."""
    without_ros = collection_path.suffix == ".py" and not _have_rclpy()
    return True if without_ros and ROS_MODULE_MARK in collection_path.read_text() else None


@pytest.fixture(scope="session")
def iss():
    return load_environment("iss")


@pytest.fixture(scope="session")
def granite():
    return load_environment("granite")


def make_problem(env, start, goal, q0=IDENTITY, q1=IDENTITY, obstacles=(), **kw) -> PlanProblem:
    return PlanProblem.create(env, State(np.asarray(start, float), np.asarray(q0, float)),
                              State(np.asarray(goal, float), np.asarray(q1, float)),
                              [Box(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in obstacles], **kw)


@pytest.fixture
def iss_translation(iss):
    return make_problem(iss, [10.9, -8.0, 4.8], [11.2, -6.8, 5.0], num_knots=30)


@pytest.fixture
def iss_rotation(iss):
    return make_problem(iss, [10.9, -8.0, 4.8], [11.1, -7.6, 4.9], q1=from_axis_angle([0.3, 0.2, 1.0], 2.0),
                        num_knots=30)


@pytest.fixture
def iss_obstacle(iss):
    return make_problem(iss, [10.9, -8.0, 4.85], [10.9, -6.0, 4.85], q1=from_axis_angle([0, 0, 1], 1.0),
                        obstacles=[([10.7, -7.2, 4.6], [11.1, -6.8, 5.1])], num_knots=30)
