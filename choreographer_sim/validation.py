"""Segment validation before execution, after Astrobee's Validator::CheckSegment, without its defects.

The segment is resampled at 10 Hz (plus every original setpoint) by integrating each setpoint
forward with its accelerations (the same model the controller follows), and then checked, in
this order; the first failure is reported with the time and the value that failed:

==============================  ==================================================================
VIOLATES_MINIMUM_SETPOINTS      fewer than 2 setpoints
VIOLATES_RESAMPLING             non-finite numbers, non-unit quaternions, time not strictly
                                increasing (the resampler needs monotonic time)
VIOLATES_MINIMUM_FREQUENCY      two setpoints more than 1 s apart (Astrobee's MIN_CONTROL_RATE)
VIOLATES_STATIONARY_ENDPOINT    the last setpoint is not at rest
VIOLATES_HARD_LIMIT_*           speed / rate at any resampled point, linear / angular acceleration
                                at any setpoint above the flight mode's hard limit (acceleration
                                limits halved when not face-forward, as Astrobee does)
VIOLATES_KEEP_IN                the robot sphere (radius ``robot_radius``: Astrobee inflates by
                                0.30 m) leaves the union of the keep-in boxes (exact: the sphere
                                keeps its radius from every notch of the union)
VIOLATES_KEEP_OUT               the robot sphere touches a keep-out box or virtual obstacle (exact
                                box distance)
==============================  ==================================================================

The zone geometry is :mod:`planner_scp.ros.zones`, the same the planner node plans with, so that a
plan the planner returns passes here. The flight code's bitmask error (CHECK_ALL ANDed with single bits, so the stationary-endpoint and
hard-limit checks never ran) and its swapped error codes are deliberately not reproduced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from choreographer_sim.codes import FlightMode, MotionResponse
from choreographer_sim.zones import ZoneSet
from planner_scp.core.segment import Segment
from planner_scp.ros import zones as _zones

MIN_CONTROL_RATE_HZ = 1.0
VALIDATION_RATE_HZ = _zones.VALIDATION_RATE_HZ


@dataclass(frozen=True)
class ValidationResult:
    """Verdict on a segment: Motion response code (SUCCESS when valid), message, time of the failure."""
    code: MotionResponse
    message: str
    time_s: float = math.nan

    @property
    def ok(self) -> bool:
        """Whether the segment may be flown."""
        return self.code is MotionResponse.SUCCESS


def resample_times(segment: Segment, rate_hz: float = VALIDATION_RATE_HZ) -> np.ndarray:
    """Every ``1 / rate_hz`` from the first setpoint, plus every setpoint time, sorted and unique."""
    return _zones.resample_times(segment.t, rate_hz)


def check_segment(segment: Segment, zones: ZoneSet, robot_radius: float, flight_mode: FlightMode,
                  faceforward: bool = True, rate_hz: float = VALIDATION_RATE_HZ,
                  limit_tolerance: float = 0.01) -> ValidationResult:
    """Validate ``segment`` (see the module docstring); SUCCESS when it may be flown."""
    n = len(segment)
    if n < 2:
        return ValidationResult(MotionResponse.VIOLATES_MINIMUM_SETPOINTS,
                                f"segment has {n} setpoint(s); at least 2 are needed")
    if not segment.is_finite():
        return ValidationResult(MotionResponse.VIOLATES_RESAMPLING, "segment contains NaN or infinite values")
    qn = np.linalg.norm(segment.orientation, axis=1)
    if np.any(np.abs(qn - 1.0) > 1e-3):
        k = int(np.argmax(np.abs(qn - 1.0)))
        return ValidationResult(MotionResponse.VIOLATES_RESAMPLING,
                                f"setpoint {k} orientation is not a unit quaternion (norm {qn[k]:.6g})", segment.t[k])
    dt = np.diff(segment.t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0)) + 1
        return ValidationResult(MotionResponse.VIOLATES_RESAMPLING,
                                f"time does not increase at setpoint {k} ({segment.t[k - 1]:.3f} s -> "
                                f"{segment.t[k]:.3f} s)", segment.t[k])
    if np.any(dt > 1.0 / MIN_CONTROL_RATE_HZ + 1e-9):
        k = int(np.argmax(dt)) + 1
        return ValidationResult(MotionResponse.VIOLATES_MINIMUM_FREQUENCY,
                                f"setpoints {k - 1} and {k} are {dt[k - 1]:.3f} s apart (at most "
                                f"{1.0 / MIN_CONTROL_RATE_HZ:g} s)", segment.t[k])
    v_end, w_end = float(np.linalg.norm(segment.velocity[-1])), float(np.linalg.norm(segment.omega[-1]))
    if v_end > 1e-3 or w_end > 1e-3:
        return ValidationResult(MotionResponse.VIOLATES_STATIONARY_ENDPOINT,
                                f"the last setpoint moves (speed {v_end:.4g} m/s, rate {w_end:.4g} rad/s)",
                                segment.t[-1])
    times = resample_times(segment, rate_hz)
    pos, _quat, vel, omega = segment.sample_many(times)
    divider = 1.0 if faceforward else 2.0
    scale = 1.0 + limit_tolerance
    checks = (
        (MotionResponse.VIOLATES_HARD_LIMIT_VEL, "speed", np.linalg.norm(vel, axis=1), times,
         flight_mode.hard_limit_vel, "m/s"),
        (MotionResponse.VIOLATES_HARD_LIMIT_OMEGA, "angular rate", np.linalg.norm(omega, axis=1), times,
         flight_mode.hard_limit_omega, "rad/s"),
        (MotionResponse.VIOLATES_HARD_LIMIT_ACCEL, "acceleration", np.linalg.norm(segment.accel, axis=1), segment.t,
         flight_mode.hard_limit_accel / divider, "m/s^2"),
        (MotionResponse.VIOLATES_HARD_LIMIT_ALPHA, "angular acceleration", np.linalg.norm(segment.alpha, axis=1),
         segment.t, flight_mode.hard_limit_alpha / divider, "rad/s^2"),
    )
    for code, what, values, when, limit, unit in checks:
        bad = values > limit * scale + 1e-9
        if np.any(bad):
            k = int(np.argmax(values))
            return ValidationResult(code, f"{what} {values[k]:.4g} {unit} at t = {when[k]:.2f} s exceeds the "
                                    f"'{flight_mode.name}' hard limit {limit:.4g} {unit}", float(when[k]))
    # earliest keep-out or keep-in violation along the resampled path
    v = _zones.check_positions(pos, zones.keep_in, zones.all_keep_outs, robot_radius, zones.all_keep_out_names)
    if v is not None:
        where = np.round(pos[v.index], 3).tolist()
        t = float(times[v.index])
        if v.kind == "keep_out":
            return ValidationResult(MotionResponse.VIOLATES_KEEP_OUT,
                                    f"keep-out zone '{v.name}' violated at t = {t:.2f} s: the robot centre "
                                    f"{where} is {v.distance:.3f} m from it (radius {robot_radius:g} m)", t)
        return ValidationResult(MotionResponse.VIOLATES_KEEP_IN,
                                f"keep-in zones left at t = {t:.2f} s: the robot sphere (radius "
                                f"{robot_radius:g} m) around {where} is not inside the keep-in zones", t)
    return ValidationResult(MotionResponse.SUCCESS, f"segment valid ({n} setpoints, {times.size} checked at "
                            f"{rate_hz:g} Hz)")
