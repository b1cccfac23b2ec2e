"""Make a guess carry what it predicts: states that agree with the discrete dynamics, a terminal state in
the goal set, unit quaternions.

A predicted trajectory (the network's cubics, a fitted or resampled solution) rarely obeys
``x_{k+1} = psi(x_k, u_k)``, and GuSTO's first subproblem, linearised about it, then starts from a
point that violates its own dynamics rows; the multiplier estimate of such a point belongs to no
primal. :func:`make_consistent` moves the guess as little as possible (least squares in the QP's
scaled units) onto the set where the RK4 map holds exactly, the start state is the problem's, the
terminal position lies in the goal polytope, the terminal attitude in the QP's attitude box and the
terminal velocity and rate are zero (a planar robot keeps its plane; a move from rest to rest at one
attitude holds it, :func:`holds_attitude`): a few Gauss-Newton steps of an
equality-constrained least-squares problem, each one sparse quasi-definite KKT solve
(:mod:`planner_scp.core.kkt`). A guess that is already
consistent (a converged solution) comes back unchanged up to rounding; an imperfect one keeps its
path and timing wherever the constraints allow. Rolling the predicted controls out from the start
would also agree with the dynamics, but drifts away from the prediction and misses the goal.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from planner_scp.core.dynamics import AD_PATTERN, BD_PATTERN, NU, NX, M, Q, R, W, discretize, rk4_step
from planner_scp.core.kkt import factorise, kkt_product
from planner_scp.core.polytopes import BALL_DIRECTIONS, BALL_INSCRIBED
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import conjugate, left_matrix, multiply, normalize
from planner_scp.core.scaling import Scaling
from planner_scp.core.trajectory import Trajectory

#: Gauss-Newton steps (the dynamics are linear but for the attitude: two leave a defect of ~1e-10)
ITERATIONS = 3
#: a Gauss-Newton step leaving every constraint residual (scaled units) at most this is the last
CONVERGED = 1e-12
#: dual regularisation of the KKT systems, refined away
REGULARISATION = 1e-10
#: components a planar robot keeps at its plane's values, and the controls it does not have
PLANAR_STATES = (2, 5, 6, 7, 10, 11)
PLANAR_CONTROLS = (2, 3, 4)
#: start and goal attitudes whose quaternions' |dot| is within this of 1 are one attitude (~1e-6 rad)
SAME_ATTITUDE = 1e-13
#: terminal rows held exactly: position, velocity, rate
_TERMINAL = np.r_[0:6, 10:13]


def dynamics_defect(problem: PlanProblem, traj: Trajectory) -> float:
    """Largest ``|psi(x_k, u_k) - x_{k+1}|`` of the RK4 map, in the QP's scaled units."""
    sc = Scaling.for_problem(problem)
    psi = rk4_step(traj.x[:-1], traj.u, problem.dt, problem.robot)
    return float(np.max(np.abs((psi - traj.x[1:]) / sc.x_scale)))


def goal_position(problem: PlanProblem, r_end: np.ndarray) -> np.ndarray:
    """``r_end`` where it lies in the QP's goal polytope, else its radial projection onto it."""
    goal = problem.goal.position
    bound = problem.goal_position_tolerance * BALL_INSCRIBED
    worst = float(np.max(BALL_DIRECTIONS @ (r_end - goal)))
    if worst <= bound:
        return np.array(r_end, dtype=float)
    return goal + (r_end - goal) * (0.999 * bound / worst)


def goal_attitude_error(problem: PlanProblem, q_end: np.ndarray) -> np.ndarray:
    """The vector part of ``q_goal^* (x) q_end``, scaled into the QP's attitude box where it lies outside
    (its sign kept: ``q`` and ``-q`` are one attitude, and the box is symmetric)."""
    vec = multiply(conjugate(problem.goal.orientation), q_end)[:3]
    bound = np.sin(problem.goal_attitude_tolerance / 2) / np.sqrt(3.0)
    worst = float(np.max(np.abs(vec)))
    return vec if worst <= bound else vec * (0.999 * bound / worst)


def holds_attitude(problem: PlanProblem) -> bool:
    """The plan's optimal attitude is the start's, held at rest: start and goal attitude are one and the
    start's rate is zero. The attitude part of the problem is its own (Euler's equations and the
    kinematics do not see the translation, the robot is a sphere to the keep-outs, the cost and the
    limits split into force and torque terms), so from rest to rest at one attitude no torque is the
    optimum; a guess's attitude motion there is noise (a network's small predicted rotation costs the
    solver an SCP iteration to remove)."""
    start = problem.start
    same = abs(float(np.dot(start.orientation, problem.goal.orientation))) >= 1.0 - SAME_ATTITUDE
    return same and not np.any(start.angular_velocity)


def make_consistent(problem: PlanProblem, guess: Trajectory, iterations: int = ITERATIONS) -> Trajectory:
    """The trajectory nearest ``guess`` that obeys the RK4 map from the problem's start and ends in the
    goal set at rest (see the module docstring); quaternion signs made continuous along the path."""
    N = problem.num_knots
    sc = Scaling.for_problem(problem)
    xs, us = sc.x_scale, sc.u_scale
    x_hat, u_hat = _prepared(problem, guess)
    x, u = x_hat.copy(), u_hat.copy()
    target = np.zeros(NX)
    target[R] = goal_position(problem, x_hat[-1, R])
    attitude = goal_attitude_error(problem, x_hat[-1, Q])
    goal_rows = left_matrix(conjugate(problem.goal.orientation))[:3]
    structure = _structure(N, problem.environment.planar)
    factor = None  # the last step's factorisation: the next one has the same pattern (ordering reused)
    step = None
    for _ in range(iterations):
        psi, Ad, Bd = discretize(x[:-1], u, problem.dt, problem.robot)
        C = structure.matrix(Ad, Bd, xs, us, goal_rows)
        rhs = [(-(psi - x[1:]) / xs).ravel(), (target - x[-1])[_TERMINAL] / xs[_TERMINAL],
               attitude - goal_rows @ x[-1, Q]]
        if structure.planar:
            rhs.append(-(u[:, PLANAR_CONTROLS] / us[list(PLANAR_CONTROLS)]).ravel())
        if step is not None and max(float(np.max(np.abs(r), initial=0.0)) for r in rhs) <= CONVERGED:
            break  # consistent already (the dynamics are linear where the attitude is held)
        deviation = np.concatenate([((x[1:] - x_hat[1:]) / xs).ravel(), ((u - u_hat) / us).ravel()])
        step, factor = _least_change(C, deviation, np.concatenate(rhs), factor)
        x[1:] += step[:NX * N].reshape(N, NX) * xs
        u += step[NX * N:].reshape(N, NU) * us
    return Trajectory(t=problem.times, x=x, u=u)


def _prepared(problem: PlanProblem, guess: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """The guess with the problem's start, unit quaternions of continuous sign and planar components fixed."""
    x = np.array(guess.x, dtype=float)
    u = np.array(guess.u, dtype=float)
    x[0] = problem.start.as_vector()
    x[:, Q] = normalize(x[:, Q])
    flips = np.cumprod(np.where(np.sum(x[1:, Q] * x[:-1, Q], axis=1) < 0, -1.0, 1.0))
    x[1:, Q] *= flips[:, None]
    if holds_attitude(problem):
        x[1:, Q], x[1:, W], u[:, M] = x[0, Q], 0.0, 0.0
    env = problem.environment
    if env.planar:
        fixed = np.zeros(NX)
        fixed[2] = env.plane_z
        x[1:, PLANAR_STATES] = fixed[list(PLANAR_STATES)]
        x[1:, Q] = normalize(x[1:, Q])
        u[:, PLANAR_CONTROLS] = 0.0
    return x, u


@lru_cache(maxsize=8)
def _structure(N: int, planar: bool) -> _Structure:
    return _Structure(N, planar)


class _Structure:
    """Index arrays of the constraint matrix (scaled variables ``dX_1..dX_N, dU_0..dU_{N-1}``): the
    linearised dynamics rows (the Jacobians' structural non-zeros only), the terminal rows and, for a
    planar robot, the absent controls. Built once per (N, planar)."""

    def __init__(self, N: int, planar: bool) -> None:
        self.N, self.planar = N, planar
        k = np.arange(N)
        nxv = NX * N
        ar, ac = AD_PATTERN
        br, bc = BD_PATTERN
        diag = (NX * k[:, None] + np.arange(NX)).ravel()  # -dX_{k+1} in row block k
        kk = np.arange(1, N)
        a_rows = (NX * kk[:, None] + ar).ravel()  # Ad_k dX_k, k >= 1
        a_cols = (NX * (kk - 1)[:, None] + ac).ravel()
        b_rows = (NX * k[:, None] + br).ravel()
        b_cols = (nxv + NU * k[:, None] + bc).ravel()
        last = NX * (N - 1)
        n_dyn = NX * N
        t_rows = n_dyn + np.arange(_TERMINAL.size)
        q_rows = n_dyn + _TERMINAL.size + np.repeat(np.arange(3), 4)
        q_cols = last + 6 + np.tile(np.arange(4), 3)
        rows = [diag, a_rows, b_rows, t_rows, q_rows]
        cols = [diag, a_cols, b_cols, last + _TERMINAL, q_cols]
        self.n_rows = n_dyn + _TERMINAL.size + 3
        if planar:
            p_cols = (nxv + NU * k[:, None] + np.asarray(PLANAR_CONTROLS)).ravel()
            rows.append(self.n_rows + np.arange(p_cols.size))
            cols.append(p_cols)
            self.n_rows += p_cols.size
        self.rows, self.cols = np.concatenate(rows), np.concatenate(cols)
        self.n_vars = nxv + NU * N

    def matrix(self, Ad: np.ndarray, Bd: np.ndarray, xs: np.ndarray, us: np.ndarray,
               goal_rows: np.ndarray) -> sp.csr_matrix:
        N = self.N
        ar, ac = AD_PATTERN
        br, bc = BD_PATTERN
        vals = [-np.ones(NX * N), (Ad[1:, ar, ac] * xs[ac] / xs[ar]).ravel(), (Bd[:, br, bc] * us[bc] / xs[br]).ravel(),
                np.ones(_TERMINAL.size), goal_rows.ravel()]
        if self.planar:
            vals.append(np.ones(N * len(PLANAR_CONTROLS)))
        return sp.csr_matrix((np.concatenate(vals), (self.rows, self.cols)), shape=(self.n_rows, self.n_vars))


def _least_change(C: sp.csr_matrix, deviation: np.ndarray, rhs: np.ndarray, like=None) -> tuple[np.ndarray, object]:
    """``argmin |deviation + d|^2`` subject to ``C d = rhs``: one quasi-definite KKT solve, refined; and
    its factorisation (``like``: one of the same pattern, refactorised in place)."""
    n = C.shape[1]
    ones = np.ones(n)
    b = np.concatenate([-deviation, rhs])
    factor = factorise(ones, C, REGULARISATION, like=like)
    sol = factor.solve(b)
    for _ in range(3):  # towards the unregularised system
        sol = sol + factor.solve(b - kkt_product(ones, C, sol))
    return sol[:n], factor
