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
VIOLATES_KEEP_IN                the robot sphere (radius ``robot_radius``) leaves the union of
                                the keep-in boxes (checked at 27 points of the sphere)
VIOLATES_KEEP_OUT               the robot sphere touches a keep-out box (exact box distance)
==============================  ==================================================================

The flight code's bitmask error (CHECK_ALL ANDed with single bits, so the stationary-endpoint and
hard-limit checks never ran) and its swapped error codes are deliberately not reproduced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from choreographer_sim.codes import FlightMode, MotionResponse
from choreographer_sim.zones import ZoneSet
from planner_scp.core.segment import Segment

MIN_CONTROL_RATE_HZ = 1.0
VALIDATION_RATE_HZ = 10.0
#: Unit directions sampled on the robot sphere for the keep-in test (centre, 6 faces, 12 edges, 8 corners).
_SPHERE_DIRS = np.array([d for d in product((-1.0, 0.0, 1.0), repeat=3)])
_SPHERE_DIRS = np.array([d / np.linalg.norm(d) if np.any(d) else d for d in _SPHERE_DIRS])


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
    grid = np.arange(segment.t[0], segment.t[-1], 1.0 / rate_hz)
    return np.unique(np.concatenate([grid, segment.t]))


def _inside_keep_in(points: np.ndarray, zones: ZoneSet, radius: float) -> np.ndarray:
    """Whether the sphere of ``radius`` around each point lies in the union of keep-in boxes."""
    ok = np.ones(points.shape[0], dtype=bool)
    for d in _SPHERE_DIRS:
        probe = points + radius * d
        inside_any = np.zeros(points.shape[0], dtype=bool)
        for box in zones.keep_in:
            inside_any |= box.contains(probe)
        ok &= inside_any
    return ok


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
    first: tuple[int, int] | None = None  # (index, keep-out box or -1 for keep-in)
    for i, box in enumerate(zones.keep_out):
        sd, _ = box.signed_distance(pos)
        bad = np.flatnonzero(sd < robot_radius)
        if bad.size and (first is None or bad[0] < first[0]):
            first = (int(bad[0]), i)
    outside = np.flatnonzero(~_inside_keep_in(pos, zones, robot_radius))
    if outside.size and (first is None or outside[0] < first[0]):
        first = (int(outside[0]), -1)
    if first is not None:
        k, i = first
        where = np.round(pos[k], 3).tolist()
        if i >= 0:
            sd = float(zones.keep_out[i].signed_distance(pos[k])[0])
            name = zones.keep_out_names[i] if i < len(zones.keep_out_names) else f"keepout_{i}"
            return ValidationResult(MotionResponse.VIOLATES_KEEP_OUT,
                                    f"keep-out zone '{name}' violated at t = {times[k]:.2f} s: the robot centre "
                                    f"{where} is {sd:.3f} m from it (radius {robot_radius:g} m)", float(times[k]))
        return ValidationResult(MotionResponse.VIOLATES_KEEP_IN,
                                f"keep-in zones left at t = {times[k]:.2f} s: the robot sphere (radius "
                                f"{robot_radius:g} m) around {where} is not inside the keep-in zones",
                                float(times[k]))
    return ValidationResult(MotionResponse.SUCCESS, f"segment valid ({n} setpoints, {times.size} checked at "
                            f"{rate_hz:g} Hz)")
