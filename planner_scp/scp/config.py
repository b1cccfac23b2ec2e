"""GuSTO's configuration: the SCP loop, the OSQP settings and the first-QP start, composed in one object.

:class:`GustoConfig` holds three small frozen parts, :class:`ScpSettings` (Algorithm 1 and its
termination), :class:`OsqpSettings` and :class:`WarmStartSettings`. Every field also has one *flat*
name (the part's field name; OSQP's with an ``osqp_`` prefix), which is what problem files'
``solver:`` sections, ``--set NAME=VALUE``, the node's parameters and older code use:
``GustoConfig(max_iterations=10)``, ``cfg.osqp_eps_abs`` and ``cfg.with_overrides({...})`` work on
flat names, ``GustoConfig(osqp=OsqpSettings(...))`` and ``cfg.osqp.eps_abs`` on the parts.
Defaults follow Astrobee's flight ``ResetSCPParams``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from planner_scp.core.errors import ProblemError

_RULES = ("(Algorithm 1 needs Delta_0 > 0, omega_max > omega_0 >= 1, 0 < rho_0 < rho_1 < 1, "
          "0 < beta_fail < 1 < beta_succ, gamma_fail > 1; stall_restart is '', 'geometric' or 'cold', "
          "stall_iterations >= 1)")


def _check(part: Any, checks: Mapping[str, bool], prefix: str = "") -> None:
    """Raise ProblemError for the first failed check (or non-finite float), named by its flat name."""
    for name, ok in checks.items():
        value = getattr(part, name)
        if not ok or (isinstance(value, float) and not math.isfinite(value)):
            raise ProblemError(prefix + name, f"invalid value {value!r} {_RULES}")


#: the guesses a stalled plan may start again from ("" turns the restart off)
STALL_RESTARTS = ("", "geometric", "cold")
#: ``osqp_fallback`` values: "" (none) or the interior-point solver that re-solves a QP OSQP left at
#: its iteration cap (scp.qp.interior_point)
QP_FALLBACKS = ("", "clarabel")


@dataclass(frozen=True)
class ScpSettings:
    """Algorithm 1's parameters and the loop's termination. ``rho_0``/``rho_1`` are the flight's 0.01 %
    and 5 % written as fractions."""

    max_iterations: int = 20  # SCP iteration cap (flight 2020: 20)
    trust_region_init: float = 100.0  # Delta_0, scaled state units
    penalty_init: float = 10.0  # omega_0 (flight: 1 on an unnormalised SI cost; 10 here, see README)
    penalty_max: float = 1e9  # omega_max
    rho_0: float = 1e-4
    rho_1: float = 0.05
    beta_succ: float = 2.0
    beta_fail: float = 0.1
    gamma_fail: float = 5.0
    constraint_tolerance: float = 5e-3  # eps on g_bar, metres of keep-out violation (clearance is 5 cm)
    convergence_tolerance: float = 1e-3  # accepted step (scaled max-norm) that counts as converged
    stop_at_fixed_point: bool = True  # ...or a candidate the next subproblem would return (scp.gusto)
    cost_tolerance: float = 1e-4  # ...or relative cost change between accepted iterates, with the
    dynamics_tolerance: float = 1e-3  # summed true-dynamics defect (scaled) below this
    trust_region_tolerance: float = 0.01  # relative slack of the trust-region test for inexact QP solutions
    lazy_trust_region: bool = True  # leave the trust-region rows out until a solution leaves the region
    scale_variables: bool = True  # solve the QP in scaled, start-relative coordinates
    time_limit_s: float = 0.0  # wall-clock budget for the whole plan (0: none)
    check_feasibility: bool = True
    blas_threads: int = 1  # BLAS threads while the plan runs (scp.threads; 0: leave BLAS's own setting)
    stall_restart: str = "geometric"  # guess a stalled plan starts again from, once ("": never; see scp.gusto)
    stall_iterations: int = 2  # stalled: this many iterations with the penalty raised and the violation not shrinking

    def __post_init__(self) -> None:
        _check(self, {
            "max_iterations": self.max_iterations >= 1, "trust_region_init": self.trust_region_init > 0,
            "penalty_init": self.penalty_init >= 1, "penalty_max": self.penalty_max > self.penalty_init,
            "rho_0": 0 < self.rho_0 < self.rho_1, "rho_1": self.rho_0 < self.rho_1 < 1,
            "beta_succ": self.beta_succ > 1, "beta_fail": 0 < self.beta_fail < 1, "gamma_fail": self.gamma_fail > 1,
            "constraint_tolerance": self.constraint_tolerance > 0,
            "trust_region_tolerance": 0 <= self.trust_region_tolerance < 1, "cost_tolerance": self.cost_tolerance >= 0,
            "dynamics_tolerance": self.dynamics_tolerance > 0, "convergence_tolerance": self.convergence_tolerance > 0,
            "time_limit_s": self.time_limit_s >= 0, "stall_restart": self.stall_restart in STALL_RESTARTS,
            "stall_iterations": self.stall_iterations >= 1,
        })


OSQP_PREFIX = "osqp_"


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP's settings for every QP of a plan (flat names ``osqp_<field>``)."""

    max_iter: int = 1000  # per QP (flight: 4000; with the Newton starts the QPs beyond 1000 are those it gave up
    # on, where more ADMM iterations bought no SCP iteration in the benchmarks: docs/benchmarks.md)
    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    eps_min: float = 1e-6  # on a 2-cycle of accepted iterates both eps are divided by 10, down to this
    polish: bool = True  # polishing recovers a high-accuracy solution from a 1e-4 ADMM solve
    rho: float = 0.1
    adaptive_rho: bool = True
    fallback: str = ""  # "clarabel": a QP left at max_iter is re-solved by an interior-point method

    def __post_init__(self) -> None:
        _check(self, {"max_iter": self.max_iter >= 1, "eps_abs": self.eps_abs >= 0, "eps_rel": self.eps_rel >= 0,
                      "eps_min": self.eps_min >= 0, "rho": self.rho > 0,
                      "fallback": self.fallback in QP_FALLBACKS}, prefix=OSQP_PREFIX)

    def solver_settings(self) -> dict[str, Any]:
        """The keyword arguments of ``osqp.OSQP.setup``."""
        return {"eps_abs": self.eps_abs, "eps_rel": self.eps_rel, "max_iter": self.max_iter,
                "polishing": self.polish, "rho": self.rho, "adaptive_rho": self.adaptive_rho,
                "warm_starting": True, "verbose": False}


@dataclass(frozen=True)
class WarmStartSettings:
    """Where ADMM starts each QP: the candidates offered (the residual picks among them; see scp.gusto)."""

    dual_warm_start: bool = True  # first QP: multipliers estimated from the guess (qp.duals), else zero
    dual_restart: bool = True  # after an accepted step: multipliers re-estimated for the new linearisation
    equality_start: bool = True  # first QP: the guess's Newton point is a start candidate (qp.newton_start)
    equality_start_max_knots: int = 2000  # ...where N <= this
    newton_restart: bool = True  # after an accepted step: the new QP's Newton point is a restart candidate
    # coarse start: a guess with at least coarse_min_inside knots inside the keep-outs (closer than the
    # safe distance) is first solved on a grid coarse_factor times coarser (same horizon), where that grid
    # has at least coarse_min_knots knots; its solution, resampled, is the plan's guess (scp.gusto)
    coarse_start: bool = True
    coarse_factor: int = 10
    coarse_min_knots: int = 40
    coarse_min_inside: int = 100

    def __post_init__(self) -> None:
        _check(self, {"equality_start_max_knots": self.equality_start_max_knots >= 0,
                      "coarse_factor": self.coarse_factor >= 2, "coarse_min_knots": self.coarse_min_knots >= 2,
                      "coarse_min_inside": self.coarse_min_inside >= 1})


#: the parts of GustoConfig: attribute name -> (part class, prefix of its fields' flat names)
PARTS: dict[str, tuple[type, str]] = {"scp": (ScpSettings, ""), "osqp": (OsqpSettings, OSQP_PREFIX),
                                      "warm_start": (WarmStartSettings, "")}
#: flat name -> (part attribute, field name, declared type)
FLAT_FIELDS: dict[str, tuple[str, str, str]] = {
    prefix + f.name: (part, f.name, str(f.type)) for part, (cls, prefix) in PARTS.items() for f in fields(cls)}


@dataclass(frozen=True, init=False)
class GustoConfig:
    """GuSTO and OSQP parameters: ``GustoConfig(max_iterations=10)`` (flat names) or by parts."""

    scp: ScpSettings = field(default_factory=ScpSettings)
    osqp: OsqpSettings = field(default_factory=OsqpSettings)
    warm_start: WarmStartSettings = field(default_factory=WarmStartSettings)

    def __init__(self, scp: ScpSettings | None = None, osqp: OsqpSettings | None = None,
                 warm_start: WarmStartSettings | None = None, **flat: Any) -> None:
        given = {"scp": scp, "osqp": osqp, "warm_start": warm_start}
        per_part: dict[str, dict[str, Any]] = {name: {} for name in PARTS}
        for name, value in flat.items():
            if name not in FLAT_FIELDS:
                raise TypeError(f"GustoConfig() got an unexpected keyword argument {name!r}")
            part, key, _ = FLAT_FIELDS[name]
            per_part[part][key] = value
        for name, (cls, _) in PARTS.items():
            base = given[name]
            if base is None:
                value = cls(**per_part[name])
            else:
                value = replace(base, **per_part[name]) if per_part[name] else base
            object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> Any:
        """Flat read access: ``cfg.max_iterations``, ``cfg.osqp_eps_abs``."""
        spec = FLAT_FIELDS.get(name)
        if spec is None or name in PARTS:
            raise AttributeError(f"'GustoConfig' object has no attribute {name!r}")
        return getattr(object.__getattribute__(self, spec[0]), spec[1])

    def with_overrides(self, overrides: Mapping[str, Any], field_prefix: str = "") -> GustoConfig:
        """A copy with flat-named ``overrides`` applied; unknown names and wrong types raise ProblemError."""
        values: dict[str, Any] = {}
        for key, value in dict(overrides).items():
            name = f"{field_prefix}.{key}" if field_prefix else key
            if key not in FLAT_FIELDS:
                raise ProblemError(name, f"unknown solver parameter (known: {', '.join(sorted(FLAT_FIELDS))})")
            kind = FLAT_FIELDS[key][2]
            if kind == "bool":
                if not isinstance(value, bool):
                    raise ProblemError(name, f"expected true or false, got {value!r}")
            elif kind == "int":
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ProblemError(name, f"expected an integer, got {value!r}")
                value = int(value)
            elif kind == "str":
                value = "" if value is None else value  # an empty YAML value, as in ``--set stall_restart=``
                if not isinstance(value, str):
                    raise ProblemError(name, f"expected a string, got {value!r}")
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                    raise ProblemError(name, f"expected a number, got {value!r}")
                value = float(value)
            values[key] = value
        try:
            return GustoConfig(self.scp, self.osqp, self.warm_start, **values)
        except ProblemError as exc:
            raise ProblemError(f"{field_prefix}.{exc.field}" if field_prefix else exc.field, exc.reason) from None

    def osqp_settings(self) -> dict[str, Any]:
        """The keyword arguments of ``osqp.OSQP.setup``."""
        return self.osqp.solver_settings()

    def to_dict(self) -> dict[str, Any]:
        """Every field by its flat name."""
        return {name: getattr(self, name) for name in FLAT_FIELDS}
