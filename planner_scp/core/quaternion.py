"""Quaternion helpers, scalar-last ``(qx, qy, qz, qw)`` Hamilton convention, vectorised.

This matches geometry_msgs/Quaternion and Eigen's coefficient order; ``q`` rotates body
vectors into the world frame and ``q_dot = 1/2 q (x) (w, 0)`` for body rates ``w``.
"""

from __future__ import annotations

import numpy as np


def normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p (x) q``."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    pv, pw = p[..., :3], p[..., 3:4]
    qv, qw = q[..., :3], q[..., 3:4]
    vec = pw * qv + qw * pv + np.cross(pv, qv)
    w = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    return np.concatenate([vec, w], axis=-1)


def left_matrix(p: np.ndarray) -> np.ndarray:
    """Matrix ``L(p)`` with ``p (x) q = L(p) q`` (for a single quaternion ``p``)."""
    x, y, z, w = np.asarray(p, dtype=float)
    return np.array([
        [w, -z, y, x],
        [z, w, -x, y],
        [-y, x, w, z],
        [-x, -y, -z, w],
    ])


def angle_between(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) between attitudes ``p`` and ``q``; sign-invariant."""
    p, q = normalize(p), normalize(q)
    d = np.clip(np.abs(np.sum(p * q, axis=-1)), 0.0, 1.0)
    return 2.0 * np.arccos(d)


def slerp(p: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Shortest-path spherical interpolation from ``p`` (s=0) to ``q`` (s=1) at fractions ``s``."""
    p, q = normalize(p), normalize(q)
    s = np.asarray(s, dtype=float)[..., None]
    d = float(np.dot(p, q))
    if d < 0:
        q, d = -q, -d
    if d > 1 - 1e-9:
        return normalize(p + s * (q - p))
    theta = np.arccos(d)
    return (np.sin((1 - s) * theta) * p + np.sin(s * theta) * q) / np.sin(theta)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate body-frame vectors ``v`` into the world frame by ``q``."""
    q = np.asarray(q, dtype=float)
    qv, qw = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(qv, v)
    return v + qw * t + np.cross(qv, t)


def from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([np.sin(angle / 2) * axis, [np.cos(angle / 2)]])


def yaw_quaternion(yaw: np.ndarray) -> np.ndarray:
    yaw = np.asarray(yaw, dtype=float)
    z = np.zeros_like(yaw)
    return np.stack([z, z, np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)
