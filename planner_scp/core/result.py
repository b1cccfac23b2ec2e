"""What a plan returns, and how it writes itself as a solution file (JSON; read back by
:func:`planner_scp.files.solution.load_solution`)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

from planner_scp.core.atomic import atomic_open
from planner_scp.core.trajectory import Trajectory


class PlanStatus(str, Enum):
    """Outcome of a plan; the string value is what the solution file and the node report."""

    SOLVED = "solved"
    FAILED = "failed"  # GuSTO's penalty weight passed omega_max, or the result failed the feasibility check
    INFEASIBLE = "infeasible"  # a convex subproblem was infeasible (e.g. horizon too short for the limits)
    MAX_ITERATIONS = "max_iterations"  # SCP iteration cap or time budget reached before convergence
    INVALID_INPUT = "invalid_input"
    CANCELLED = "cancelled"


@dataclass(frozen=True)
class IterationRecord:
    """One GuSTO iteration, as passed to the ``callback`` of :func:`planner_scp.scp.gusto.plan`."""

    iteration: int
    accepted: bool
    reason: str  # "accepted", "trust_region", "accuracy", "qp_failed"
    rho: float  # model-accuracy ratio (nan when not computed)
    trust_region: float  # Delta used for this QP
    penalty: float  # omega used for this QP
    step: float  # max_k |x_k - x_ref_k|_inf in scaled units
    constraint_violation: float  # g-bar of the candidate: largest keep-out violation, m
    cost: float
    qp_iterations: int
    qp_status: str
    qp_time_s: float
    qp_start: str = ""  # where ADMM began this QP: guess | equality (first QP); kept | estimate | newton
    qp_solver: str = "osqp"  # whose solution was taken: osqp, or the fallback (osqp_fallback) after OSQP's cap
    fallback_iterations: int = 0  # the fallback's interior-point iterations on this QP (0: it did not run)
    coarse: bool = False  # an iteration of the coarse start (on PlanResult.coarse_knots knots), not of the plan's grid


@dataclass
class PlanResult:
    status: PlanStatus
    message: str
    trajectory: Trajectory | None = None
    cost: float = math.nan
    scp_iterations: int = 0
    qp_iterations: int = 0
    newton_steps: int = 0  # dual active-set steps of the Newton starts (scp.qp.newton_start), beside OSQP's
    solve_time_s: float = 0.0
    qp_time_s: float = 0.0  # wall time inside OSQP calls
    newton_time_s: float = 0.0  # wall time of the Newton starts (KKT factorisations and dual active-set steps)
    initial_guess: str = ""
    initial_trajectory: Trajectory | None = None
    first_qp_start: str = ""  # where ADMM began the first QP: "equality" (the guess's Newton point) or "guess"
    restart: str = ""  # the guess a stalled plan started again from, and when (scp.gusto); "" when it did not
    coarse_knots: int = 0  # N of the coarse start the plan began with (scp.gusto); 0 when it had none
    limits: dict[str, float] = field(default_factory=dict)
    robot_radius: float = math.nan
    clearance: float = math.nan
    goal_tolerance: dict[str, float] = field(default_factory=dict)
    violations: dict[str, float] = field(default_factory=dict)
    history: list[IterationRecord] = field(default_factory=list)
    problem_name: str = ""
    environment: str = ""

    @property
    def solved(self) -> bool:
        return self.status is PlanStatus.SOLVED

    def add_work(self, other: PlanResult) -> None:
        """Count ``other``'s iterations, Newton steps and solver times as this plan's too (a stage or an
        attempt of the same plan; the wall time is the caller's to add where it is not counted already)."""
        self.scp_iterations += other.scp_iterations
        self.qp_iterations += other.qp_iterations
        self.newton_steps += other.newton_steps
        self.qp_time_s += other.qp_time_s
        self.newton_time_s += other.newton_time_s

    @property
    def overhead_time_s(self) -> float:
        """Wall time outside OSQP and the Newton starts: linearisation, guess path, checks, Python."""
        return max(0.0, self.solve_time_s - self.qp_time_s - self.newton_time_s)

    def to_dict(self) -> dict[str, Any]:
        traj = self.trajectory
        init = self.initial_trajectory
        return json_safe({
            "status": self.status.value,
            "message": self.message,
            "problem": self.problem_name,
            "environment": self.environment,
            "t": traj.t.tolist() if traj is not None else [],
            "x": traj.x.tolist() if traj is not None else [],
            "u": traj.u.tolist() if traj is not None else [],
            "cost": self.cost,
            "scp_iterations": self.scp_iterations,
            "qp_iterations": self.qp_iterations,
            "newton_steps": self.newton_steps,
            "solve_time_s": self.solve_time_s,
            "solve_time_split_s": {"qp_solver": self.qp_time_s, "newton_start": self.newton_time_s,
                                   "python": self.overhead_time_s},
            "initial_guess": self.initial_guess,
            "initial_guess_x": init.x.tolist() if init is not None else [],
            "first_qp_start": self.first_qp_start,
            "restart": self.restart,
            "coarse_knots": self.coarse_knots,
            "limits": self.limits,
            "robot_radius": self.robot_radius,
            "clearance": self.clearance,
            "goal_tolerance": self.goal_tolerance,
            "violations": self.violations,
            "history": [asdict(h) for h in self.history],
        })

    def save(self, path: str | Path) -> None:
        """Write the solution file atomically (a crash never leaves half a file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1)


def json_safe(obj: Any) -> Any:
    """JSON has no NaN/inf: write them as null (recursively through dicts, lists and tuples)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj
