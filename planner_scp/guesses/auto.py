"""The ``auto`` initial guess: score several candidates cheaply before the first QP, start from the best.

Candidates: the straight line (``cold``), the geometric path around the keep-outs (obstacles and
zone keep-outs), the straight line pushed out of the boxes (``pushed``, where it crosses one), and
whatever the registry offers (:func:`~planner_scp.guesses.registry.candidate_sources`: the learning
room's network guess ``nn``, when a model is available and its input is not out of distribution; it
goes first, so it wins ties).
Each is scored on what makes GuSTO's first iterations expensive, all in the QP's scaled units:

* collision depth: summed keep-out violation ``max(d_safe - sd, 0)`` over knots and boxes (the obstacles
  and the zone keep-outs);
* dynamics residual: summed ``|psi(x_k, u_k) - x_{k+1}|`` of the true discrete dynamics;
* limit violations: summed excess of ``||v||, ||w||, ||F||, ||M||`` over their limits;
* predicted cost: the guess's mean control cost per knot, normalised at full force.

``score = w_collision * depth + residual + limits + w_cost * cost``; the lowest score wins and
its kind is reported as ``auto:<kind>`` in the plan result (and from there in the node's status
and the bags).

Except where the straight line already does (:func:`cold_suffices`): on a *convex* problem (no
keep-out box and no attitude change beyond the goal tolerance) translation is linear and the cold
guess's attitude (constant, at rest) is exactly the optimal one, so the first subproblem
linearised at the cold guess *is* the problem. Every guess then converges in the same two SCP
iterations and differs only in where ADMM starts, and measured over such problems the cold start
is as good as any other while any other pick is often worse (docs/benchmarks.md). The same holds
nearly when the boxes leave the straight line clear (by the safe distance) and the attitude turns
by less than ``NEAR_CONVEX_ROTATION``: the keep-out rows are inactive at the cold guess and the
attitude's linearisation error is small; the threshold was chosen on the validation seed
(docs/benchmarks.md). ``auto`` takes the cold guess in both cases.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner_scp.core.dynamics import R, V, W, discretize
from planner_scp.core.problem import PlanProblem
from planner_scp.core.quaternion import angle_between
from planner_scp.core.scaling import Scaling
from planner_scp.core.trajectory import Trajectory
from planner_scp.guesses.cold import cold_guess
from planner_scp.guesses.geometric import geometric_guess, pushed_guess
from planner_scp.guesses.registry import candidate_sources

COLLISION_WEIGHT = 20.0
COST_WEIGHT = 0.1
#: largest start-to-goal attitude change (rad) for which a collision-free straight line is taken as is
NEAR_CONVEX_ROTATION = 0.5


@dataclass(frozen=True)
class CandidateScore:
    kind: str
    collision: float
    residual: float
    limits: float
    cost: float

    @property
    def total(self) -> float:
        return COLLISION_WEIGHT * self.collision + self.residual + self.limits + COST_WEIGHT * self.cost


def score(problem: PlanProblem, traj: Trajectory, kind: str) -> CandidateScore:
    sc = Scaling.for_problem(problem)
    lim = problem.limits
    x, u = traj.x, traj.u
    depth = 0.0
    for box in problem.keep_outs:  # the obstacles and the zone keep-outs, as the paths of guesses.geometric
        sd, _ = box.signed_distance(x[:, R])
        depth += float(np.sum(np.maximum(problem.safe_distance - sd, 0.0)))
    psi, _, _ = discretize(x[:-1], u, problem.dt, problem.robot)
    residual = float(np.sum(np.linalg.norm((psi - x[1:]) / sc.x_scale, axis=1)))
    excess = 0.0
    for values, limit in ((x[:, V], lim.v_max), (x[:, W], lim.w_max), (u[:, :3], lim.f_max), (u[:, 3:], lim.m_max)):
        excess += float(np.sum(np.maximum(np.linalg.norm(values, axis=1) / limit - 1.0, 0.0)))
    cost = float(np.mean(np.sum((u[:, :3] / lim.f_max) ** 2, axis=1) + np.sum((u[:, 3:] / lim.f_max) ** 2, axis=1)))
    return CandidateScore(kind, depth / sc.length, residual, excess, cost)


def candidates(problem: PlanProblem, cold: Trajectory | None = None) -> list[tuple[str, Trajectory]]:
    """The candidate guesses available for ``problem`` (a registered one only where it offers a guess);
    ``cold``: the problem's cold guess, when the caller has built it already."""
    out = [("cold", cold_guess(problem) if cold is None else cold), ("geometric", geometric_guess(problem))]
    pushed = pushed_guess(problem)
    if pushed is not None:
        out.append(("pushed", pushed))
    for kind, source in candidate_sources():
        traj = source(problem)
        if traj is not None:
            out.insert(0, (kind, traj))
    return out


def is_convex(problem: PlanProblem) -> bool:
    """No keep-out box (obstacle or zone keep-out) and no attitude change beyond the goal tolerance:
    GuSTO's QP is the problem."""
    return not problem.keep_outs and _rotation(problem) <= problem.goal_attitude_tolerance


def cold_suffices(problem: PlanProblem, cold: Trajectory | None = None) -> bool:
    """Convex, or nearly: the straight line clears every box and the attitude turns < NEAR_CONVEX_ROTATION."""
    if is_convex(problem):
        return True
    if _rotation(problem) >= NEAR_CONVEX_ROTATION:
        return False
    if cold is None:
        cold = cold_guess(problem)
    return score(problem, cold, "cold").collision == 0.0


def _rotation(problem: PlanProblem) -> float:
    return float(angle_between(problem.start.orientation, problem.goal.orientation))


def auto_guess(problem: PlanProblem) -> tuple[Trajectory, str]:
    """The best-scoring candidate and ``auto:<kind>`` (the cold guess where :func:`cold_suffices`)."""
    cold = cold_guess(problem)
    if cold_suffices(problem, cold):
        return cold, "auto:cold"
    scored = [(score(problem, traj, kind), traj) for kind, traj in candidates(problem, cold)]
    best, traj = min(scored, key=lambda item: item[0].total)
    return traj, f"auto:{best.kind}"
