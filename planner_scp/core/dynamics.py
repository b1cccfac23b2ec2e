"""Astrobee 6-DOF rigid-body dynamics, its Jacobians and the discretisation GuSTO uses.

State ``x = (r, v, q, w)`` (13), control ``u = (F, M)`` (6), see the README conventions:

    r' = v,  v' = F / m,  q' = 1/2 q (x) (w, 0),  w' = J^-1 (M - w x J w)

Discretisation: controls are held constant over each interval (zero-order hold) and one
classical Runge-Kutta 4 step maps ``x_k`` to ``x_{k+1}``. RK4 is exact for the translational
double integrator (a quadratic in time) and fourth-order accurate for the attitude; its
Jacobians are propagated through the four stages, so the linearisation GuSTO uses is the
exact derivative of the discrete map. All functions are vectorised over leading axes.
"""

from __future__ import annotations

import numpy as np

from planner_scp.core.problem import RobotModel

NX = 13
NU = 6
R, V, Q, W = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13)
F, M = slice(0, 3), slice(3, 6)


def _omega_matrix(w: np.ndarray) -> np.ndarray:
    """Omega(w) (..., 4, 4) with ``q (x) (w, 0) = Omega(w) q``."""
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    out = np.zeros(w.shape[:-1] + (4, 4))
    out[..., 0, 1], out[..., 0, 2], out[..., 0, 3] = wz, -wy, wx
    out[..., 1, 0], out[..., 1, 2], out[..., 1, 3] = -wz, wx, wy
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 3] = wy, -wx, wz
    out[..., 3, 0], out[..., 3, 1], out[..., 3, 2] = -wx, -wy, -wz
    return out


def _xi_matrix(q: np.ndarray) -> np.ndarray:
    """Xi(q) (..., 4, 3) with ``q (x) (w, 0) = Xi(q) w``."""
    qx, qy, qz, qw = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (4, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = qw, -qz, qy
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = qz, qw, -qx
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -qy, qx, qw
    out[..., 3, 0], out[..., 3, 1], out[..., 3, 2] = -qx, -qy, -qz
    return out


def _skew(a: np.ndarray) -> np.ndarray:
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    out = np.zeros(a.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -az, ay
    out[..., 1, 0], out[..., 1, 2] = az, -ax
    out[..., 2, 0], out[..., 2, 1] = -ay, ax
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (np.cross without its axis bookkeeping, which dominates at these sizes)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def continuous(x: np.ndarray, u: np.ndarray, robot: RobotModel) -> np.ndarray:
    """x' = f(x, u)."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    J = robot.inertia
    w = x[..., W]
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    qx, qy, qz, qw = x[..., 6], x[..., 7], x[..., 8], x[..., 9]
    out = np.empty(np.broadcast_shapes(x.shape[:-1], u.shape[:-1]) + (NX,))
    out[..., R] = x[..., V]
    out[..., V] = u[..., F] / robot.mass
    out[..., 6] = 0.5 * (wz * qy - wy * qz + wx * qw)  # 1/2 Omega(w) q, written out
    out[..., 7] = 0.5 * (wx * qz - wz * qx + wy * qw)
    out[..., 8] = 0.5 * (wy * qx - wx * qy + wz * qw)
    out[..., 9] = -0.5 * (wx * qx + wy * qy + wz * qz)
    out[..., W] = (u[..., M] - _cross(w, J * w)) / J
    return out


def continuous_jacobians(x: np.ndarray, u: np.ndarray, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """(df/dx (..., 13, 13), df/du (..., 13, 6))."""
    A = _state_jacobian(np.asarray(x, dtype=float), robot)
    return A, np.broadcast_to(_control_jacobian(robot), A.shape[:-2] + (NX, NU)).copy()


def _state_jacobian(x: np.ndarray, robot: RobotModel) -> np.ndarray:
    A = np.zeros(x.shape[:-1] + (NX, NX))
    A[..., R, V] = np.eye(3)
    A[..., 6:, 6:] = _attitude_jacobian(x, robot)
    return A


def _attitude_jacobian(x: np.ndarray, robot: RobotModel) -> np.ndarray:
    """d(q', w')/d(q, w) (..., 7, 7): the attitude's block of df/dx (it depends on q and w only, and
    nothing else of the state depends on them)."""
    J = robot.inertia
    w = x[..., W]
    A = np.zeros(x.shape[:-1] + (7, 7))
    A[..., 0:4, 0:4] = 0.5 * _omega_matrix(w)
    A[..., 0:4, 4:7] = 0.5 * _xi_matrix(x[..., Q])
    # d/dw of -(w x Jw) = -(skew(w) J - skew(J w))
    A[..., 4:7, 4:7] = -(_skew(w) * J[None, :] - _skew(J * w)) / J[:, None]
    return A


def _control_jacobian(robot: RobotModel) -> np.ndarray:
    """df/du: constant (forces in the world frame, moments in the body frame)."""
    B = np.zeros((NX, NU))
    B[V, F] = np.eye(3) / robot.mass
    B[W, M] = np.diag(1.0 / robot.inertia)
    return B


def rk4_step(x: np.ndarray, u: np.ndarray, dt: float, robot: RobotModel) -> np.ndarray:
    """One RK4 step of length ``dt`` with ``u`` held constant."""
    k1 = continuous(x, u, robot)
    k2 = continuous(x + 0.5 * dt * k1, u, robot)
    k3 = continuous(x + 0.5 * dt * k2, u, robot)
    k4 = continuous(x + dt * k3, u, robot)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def discretize(x: np.ndarray, u: np.ndarray, dt: float, robot: RobotModel
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete map and its Jacobians at ``(x, u)``: ``(psi (K,13), Ad (K,13,13), Bd (K,13,6))``.

    ``x_{k+1} ~ psi + Ad (x - x_ref) + Bd (u - u_ref)``. The Jacobians are block diagonal: the
    translation's (position and velocity from the force) are RK4's of the double integrator, the same
    at every knot (``I + h A``, ``h B + h^2/2 A B``); only the attitude's 7 x 7 block (quaternion and
    rate from the moment) is propagated through the four stages, knot by knot.
    """
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    h = dt
    k1 = continuous(x, u, robot)
    x2 = x + 0.5 * h * k1
    k2 = continuous(x2, u, robot)
    x3 = x + 0.5 * h * k2
    k3 = continuous(x3, u, robot)
    x4 = x + h * k3
    k4 = continuous(x4, u, robot)
    psi = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    eye = np.eye(7)
    b = _control_jacobian(robot)[6:, M]  # d(q', w')/dM
    A1 = _attitude_jacobian(x, robot)
    A2 = _attitude_jacobian(x2, robot)
    dk2x = A2 @ (eye + 0.5 * h * A1)
    dk2u = A2 @ (0.5 * h * b) + b
    A3 = _attitude_jacobian(x3, robot)
    dk3x = A3 @ (eye + 0.5 * h * dk2x)
    dk3u = A3 @ (0.5 * h * dk2u) + b
    A4 = _attitude_jacobian(x4, robot)
    dk4x = A4 @ (eye + h * dk3x)
    dk4u = A4 @ (h * dk3u) + b
    lead = x.shape[:-1]
    Ad = np.zeros(lead + (NX, NX))
    Bd = np.zeros(lead + (NX, NU))
    Ad[..., 6:, 6:] = eye + h / 6.0 * (A1 + 2 * dk2x + 2 * dk3x + dk4x)
    Bd[..., 6:, M] = h / 6.0 * (b + 2 * dk2u + 2 * dk3u + dk4u)
    Ad[..., 0:6, 0:6] = np.eye(6)
    Ad[..., R, V] = h * np.eye(3)
    Bd[..., R, F] = 0.5 * h * h / robot.mass * np.eye(3)
    Bd[..., V, F] = h / robot.mass * np.eye(3)
    return psi, Ad, Bd


def rollout(x0: np.ndarray, u: np.ndarray, dt: float, robot: RobotModel, substeps: int = 1,
            renormalize: bool = False) -> np.ndarray:
    """Integrate controls ``u`` (N, 6), each held for ``dt``, from ``x0``: states (N+1, 13).

    ``substeps`` RK4 steps per interval; used by the feasibility check and the simulator.
    """
    u = np.asarray(u, dtype=float)
    xs = np.empty((u.shape[0] + 1, NX))
    xs[0] = x0
    h = dt / substeps
    x = np.array(x0, dtype=float)
    for k in range(u.shape[0]):
        for _ in range(substeps):
            x = rk4_step(x, u[k], h, robot)
            if renormalize:
                x[Q] /= np.linalg.norm(x[Q])
        xs[k + 1] = x
    return xs


# structural non-zeros of the discrete Jacobians (see discretize): what the QP and the guess path store
_AD_BLOCKS = [(R, R, "diag"), (R, V, "diag"), (V, V, "diag"), (Q, Q, "full"), (Q, W, "full"), (W, W, "full")]
_BD_BLOCKS = [(R, slice(0, 3), "diag"), (V, slice(0, 3), "diag"), (Q, slice(3, 6), "full"), (W, slice(3, 6), "full")]


def _pattern(blocks: list) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = [], []
    for rs, cs, kind in blocks:
        r = np.arange(rs.start, rs.stop)
        c = np.arange(cs.start, cs.stop)
        if kind == "diag":
            rows.append(r)
            cols.append(c)
        else:
            rr, cc = np.meshgrid(r, c, indexing="ij")
            rows.append(rr.ravel())
            cols.append(cc.ravel())
    return np.concatenate(rows), np.concatenate(cols)


#: (rows, columns) of the entries of one knot's Ad and Bd that can be non-zero
AD_PATTERN = _pattern(_AD_BLOCKS)
BD_PATTERN = _pattern(_BD_BLOCKS)
