"""The mission runner: replay a scripted test session through the choreographer, into one bag.

``planner-scp mission config/missions/iss_conops.yaml`` (also ``ros2 run planner_scp mission``):
start the one-process system (recorder, planner_scp, trapezoidal planner, simulator,
choreographer), undock and go HOME with the trapezoidal planner, then fly every trajectory of
the mission file as a round trip from HOME, once per mode (cold, then warm), with the
trajectory's virtual keep-out boxes and planner overrides pushed through the choreographer's
``plan_*`` parameters (the paper's dynamic iteration/tolerance/discretisation parameters).

Operational logic (the paper's): a leg is aborted when localization confidence is lost
(``gnc/ekf`` covariance of a lost estimate), when the choreographer reports a tracking
tolerance violation, or when the motion fails otherwise (plan or validation failure); then the robot is stopped, recovered to HOME with the fallback planner,
the trajectory is marked aborted and the session goes on with the next one. Every step is
announced on ``/mission/event`` (DiagnosticStatus key/values: event, trajectory, category,
mode, leg, ...) so that the post-flight analysis can label the plans from the bag alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from choreographer_sim.load_gauge import LoadGauge
from choreographer_sim.mission_file import Mission, MissionError, Pose, load_mission

#: choreographer dynamic parameters for each mission planner parameter
PUSHED = {"time_step_s": "plan_time_step_s", "num_knots": "plan_num_knots", "max_iterations": "plan_max_iterations",
          "osqp_max_iter": "plan_osqp_max_iter", "osqp_eps_abs": "plan_osqp_eps_abs", "osqp_eps_rel": "plan_osqp_eps_rel",
          "convergence_tolerance": "plan_convergence_tolerance", "initial_guess": "plan_initial_guess",
          "model_path": "plan_model_path"}
MOTION_SUCCESS = (1, 2)  # SUCCESS, ALREADY_THERE
REST_SPEED = 2e-3  # m/s: after a recovery the next trajectory waits for the robot to be this still
REST_RATE = 2e-3  # rad/s
TOLERANCE_CODES = range(-26, -21)  # TOLERANCE_VIOLATION_*
CANCELLED = -38
MISSION_TOPICS = ("/mission/event", "/mob/planner_scp/plan/status", "/mob/planner_scp/plan/result",
                  "/mob/planner_scp/plan/initial_guess")
STACK_NICENESS = 10  # `planner-scp mission`: the stack's process gives way to the planner's (give_way_to_planner)
LOST_VARIANCE = 50.0  # gnc/ekf position variance of a lost estimate (the simulator reports 1e2)
#: the most messages a second of wall time, per topic, that the mission asks of its simulator: its seven
#: telemetry topics and /clock all reach the recorder in the stack's one Python process, which shares them
#: with the simulator's stepping; at 62.5 Hz of sim time a 10x session offered it ~4,000 messages a second,
#: and it dropped most of them (and took CPU from the planner's process)
TELEMETRY_WALL_HZ = 50.0


def telemetry_rates_hz(real_time_factor: float) -> tuple[float, float]:
    """The simulator's telemetry and /clock rates (Hz of sim time) for a session at ``real_time_factor``: its
    defaults (the flight's 62.5 Hz, and 10 Hz) where they stay under TELEMETRY_WALL_HZ of wall time, else
    that / factor."""
    from choreographer_sim.ros.sim_node import PARAMETER_DEFAULTS

    cap = TELEMETRY_WALL_HZ / real_time_factor
    return (min(float(PARAMETER_DEFAULTS["telemetry_rate_hz"]), cap),
            min(float(PARAMETER_DEFAULTS["clock_rate_hz"]), cap))


@dataclass
class LegOutcome:
    trajectory: str
    category: str
    mode: str
    leg: int
    response: int
    message: str
    aborted: bool = False
    reason: str = ""
    plan: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0


@dataclass
class MissionSummary:
    name: str
    bag: str
    legs: list[LegOutcome] = field(default_factory=list)
    aborted_trajectories: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def succeeded(self) -> int:
        return sum(1 for leg in self.legs if leg.response in MOTION_SUCCESS and not leg.aborted)

    def line(self) -> str:
        return (f"mission {self.name}: {self.succeeded}/{len(self.legs)} legs flown, "
                f"{len(self.aborted_trajectories)} trajectories aborted "
                f"({', '.join(self.aborted_trajectories) or 'none'}), {self.wall_s:.0f} s; bag {self.bag}")


class _Telemetry:
    """Mission-side subscription: the EKF confidence (lost localization aborts a leg).

    The plan figures of a leg come from its motion result, which the choreographer writes after it has
    joined the planner's status and segment (docs/ros_interface.md, "Joining a goal's status and its
    segment"), not from a subscription of our own to plan/status, which is not ordered with the result."""

    def __init__(self, node: Any) -> None:
        from nav_msgs.msg import Odometry

        from planner_scp.ros.qos import RELIABLE

        self.lock = threading.Lock()
        self.lost = False
        self.speed = 0.0  # |v| of the estimate, m/s
        self.rate = 0.0  # |w| of the estimate, rad/s
        node.create_subscription(Odometry, "gnc/ekf", self._on_ekf, RELIABLE)

    def _on_ekf(self, msg: Any) -> None:
        v, w = msg.twist.twist.linear, msg.twist.twist.angular
        with self.lock:
            self.lost = msg.pose.covariance[0] >= LOST_VARIANCE
            self.speed = (v.x * v.x + v.y * v.y + v.z * v.z) ** 0.5
            self.rate = (w.x * w.x + w.y * w.y + w.z * w.z) ** 0.5


def plan_figures(motion_values: dict[str, str]) -> dict[str, str]:
    """The SCP plan's figures (solve_time_s, scp_iterations, ...) from a motion result's ``plan_*`` values
    (empty when no SCP plan answered)."""
    if motion_values.get("planner") != "scp" or "plan_response" not in motion_values:
        return {}
    return {k[len("plan_"):]: v for k, v in motion_values.items() if k.startswith("plan_")}


class MissionRunner:
    """Flies one :class:`Mission` on a :class:`choreographer_sim.ros.system.SimSystem`."""

    def __init__(self, mission: Mission, bag_root: str | Path = "bags", real_time_factor: float | None = None,
                 domain_id: int | None = None, out: Callable[[str], None] = print, leg_timeout_s: float = 600.0,
                 quiet_nodes: bool = True, stack_niceness: int = 0):
        self.mission = mission
        self.stack_niceness = stack_niceness
        self.bag_root = Path(bag_root)
        self.real_time_factor = real_time_factor or mission.real_time_factor
        self.load: LoadGauge | None = None  # while a session runs (it has a worker process)
        self.domain_id = domain_id
        self.out = out
        self.leg_timeout_s = leg_timeout_s
        # node logs still reach /rosout (and the bag); only their console copy is dropped
        self.ros_args = ("--disable-stdout-logs",) if quiet_nodes else ()

    # ------------------------------------------------------------------ helpers
    def _event(self, event: str, message: str = "", **values: Any) -> None:
        from planner_scp.ros import convert as rc

        msg = rc.make_status("mission", 0, message or event, {"event": event, **values}, "mission")
        self._pub_event.publish(msg)

    def _set(self, node: Any, values: dict[str, Any]) -> None:
        from choreographer_sim.ros.system import to_parameters

        results = node.set_parameters(to_parameters(values))
        bad = [f"{name}: {r.reason}" for name, r in zip(values, results) if not r.successful]
        if bad:
            raise MissionError("parameters", "; ".join(bad))

    def _pushed(self, overrides: dict[str, Any], initial_guess: str) -> dict[str, Any]:
        """The choreographer's plan_* values for one trajectory's mode: every pushed planner parameter.

        One that neither the mission's defaults nor the trajectory set is pushed at the planner's
        own default (the model path: the shipped model of the chosen guess), so that an override of
        an earlier trajectory (an iteration limit, a model) cannot silently carry over to this one.
        """
        from planner_scp.ros.params import PARAMETERS as PLANNER_PARAMETERS

        params = {**self.mission.defaults, **overrides, "initial_guess": initial_guess}
        if "time_step_s" in params and "num_knots" not in params:
            params["num_knots"] = 0  # N from the time step (the planner's rule: N = ceil(T / dt))
        for key in PUSHED:
            if key not in params:
                params[key] = PLANNER_PARAMETERS[key].default
        if not params["model_path"]:
            from planner_scp.learning.runtime.warm_start import model_path_for

            params["model_path"] = str(model_path_for(initial_guess))
        out: dict[str, Any] = {}
        for key, value in params.items():
            if key in PUSHED:
                out[PUSHED[key]] = float(value) if PUSHED[key].endswith(("_s", "_abs", "_rel", "tolerance")) else value
        return out

    def _move(self, pose: Pose, label: str) -> tuple[int, str, dict[str, str]]:
        client = self.system.client
        goal = client.send_move([(pose.position, pose.orientation)])
        return client.wait_result(goal, self.leg_timeout_s)

    def _recover_home(self) -> tuple[int, str]:
        """Stop, clear virtual zones and injected faults, fly HOME with the fallback planner."""
        sim, chor = self.system.simulator, self.system.choreographer
        self._set(sim, {"lost_regions": []})
        self._wait_for(lambda t: not t.lost, 10.0)  # relocalized: a confident estimate
        self._set(chor, {"planner": self.mission.fallback_planner, "keepout_boxes": []})
        code, message, _ = self._move(self.mission.home, "recover")
        self._set(chor, {"planner": self.mission.planner})
        # an aborted motion can leave the robot drifting inside HOME's tolerance (ALREADY_THERE):
        # the next trajectory must plan from rest, or its first plan starts with the drift
        self._wait_for(lambda t: t.speed < REST_SPEED and t.rate < REST_RATE, 20.0)
        return code, message

    def _wait_for(self, condition: Callable[[_Telemetry], bool], timeout_s: float) -> None:
        """Poll the telemetry (under its lock) until ``condition`` holds or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.telemetry.lock:
                if condition(self.telemetry):
                    return
            time.sleep(0.05)

    # ------------------------------------------------------------------ the session
    def run(self, only: Sequence[str] | None = None) -> MissionSummary:
        from choreographer_sim.bag import new_run_id
        from choreographer_sim.ros.system import CORE_TOPICS, SimSystem
        from planner_scp.ros.qos import RELIABLE

        m = self.mission
        t0 = time.monotonic()
        env = m.environment.name
        run_id = new_run_id(m.name)
        telemetry_hz, clock_hz = telemetry_rates_hz(self.real_time_factor)
        sim_params = {"environment": env, "initial_position": list(m.dock.position),
                      "initial_orientation": list(m.dock.orientation), "real_time_factor": self.real_time_factor,
                      "telemetry_rate_hz": telemetry_hz, "clock_rate_hz": clock_hz}
        chor_params = {"environment": env, "planner": m.fallback_planner}  # its own deadline (10 s, as Astrobee's)
        # the gauge's worker starts before the stack gives way, so it keeps the planner's priority
        with LoadGauge() as self.load, SimSystem(
                domain_id=self.domain_id, bag_root=self.bag_root, run_id=run_id, planner_params={"environment": env},
                choreographer_params=chor_params, simulator_params=sim_params, ros_args=self.ros_args,
                planner_process=True) as system:
            self.system = system
            from diagnostic_msgs.msg import DiagnosticStatus

            self._pub_event = system.client.create_publisher(DiagnosticStatus, "/mission/event", RELIABLE)
            from geometry_msgs.msg import PointStamped

            self._pub_hazard = system.client.create_publisher(PointStamped, "mob/mapper/hazard", RELIABLE)
            self.telemetry = _Telemetry(system.client)
            system.wait_ready(timeout_s=60.0, topics=(*CORE_TOPICS, *MISSION_TOPICS))
            niceness = give_way_to_planner(self.stack_niceness)
            self.load.calibrate()
            summary = MissionSummary(m.name, str(system.bag_path))
            self._event("session_start", f"mission {m.name}", mission=m.name, environment=env,
                        trajectories=len(m.trajectories), stack_niceness=niceness,
                        real_time_factor=self.real_time_factor, telemetry_rate_hz=telemetry_hz, clock_rate_hz=clock_hz)
            self.out(f"mission {m.name}: {len(m.trajectories)} trajectories in '{env}', bag {system.bag_path}")
            for label, pose in (("undock", m.undock), ("home", m.home)):
                if label == "undock":  # Astrobee's dock action: its own straight move, exempt from zone validation
                    self._set(system.choreographer, {"enable_validation": False})
                try:
                    code, message, _ = self._move(pose, label)
                finally:
                    self._set(system.choreographer, {"enable_validation": True})
                self.out(f"  {label}: {code} {message}")
                if code not in MOTION_SUCCESS:
                    raise RuntimeError(f"{label} failed ({code}): {message}")
            self._set(system.choreographer, {"planner": m.planner})
            for traj in m.trajectories:
                if only and traj.id not in only:
                    continue
                self._fly(traj, summary)
            summary.wall_s = time.monotonic() - t0
            self._event("session_end", summary.line(), legs=len(summary.legs), succeeded=summary.succeeded,
                        aborted=len(summary.aborted_trajectories))
            time.sleep(1.5)  # let the recorder flush the last messages
        self.out(summary.line())
        return summary

    def _fly(self, traj, summary: MissionSummary) -> None:
        m, system = self.mission, self.system
        boxes = [v for b in traj.obstacles for v in (*b.lo.tolist(), *b.hi.tolist())]
        aborted_any = False
        for mode in m.modes:
            pushed = self._pushed(dict(traj.overrides), m.modes[mode])
            if m.adapt_to_load and self.load is not None:
                slowdown = self.load.slowdown()
                limits = degraded_limits(slowdown, pushed)
                pushed.update(limits)
                if limits:
                    self._event("load", f"machine {slowdown:.1f}x slower than at the start: {limits}",
                                trajectory=traj.id, mode=mode, slowdown=f"{slowdown:.2f}",
                                **{k: str(v) for k, v in limits.items()})
            self._set(system.choreographer, {"keepout_boxes": boxes, **pushed})
            for i, (_, goal) in enumerate(traj.legs(m.home)):
                outcome = self._leg(traj, mode, i, goal)
                summary.legs.append(outcome)
                line = (f"  {traj.id:4s} {traj.category:13s} {mode:4s} leg {i + 1}/{len(traj.legs(m.home))}: "
                        f"{outcome.response:4d} {outcome.message[:60]}")
                if outcome.plan:
                    p = outcome.plan
                    line += (f" | plan {float(p.get('solve_time_s', 'nan')):.2f} s, {p.get('scp_iterations', '?')} SCP / "
                             f"{p.get('qp_iterations', '?')} QP it, guess {p.get('initial_guess', '?')}")
                    if p.get("restart"):
                        line += f", restarted from {str(p['restart']).split(' (')[0]}"
                self.out(line)
                if outcome.aborted:
                    aborted_any = True
                    code, message = self._recover_home()
                    self._event("fallback", f"recovered to HOME: {code} {message}", trajectory=traj.id, mode=mode,
                                motion_response=code)
                    self.out(f"  {traj.id} {mode}: ABORTED ({outcome.reason}); recovery to HOME: {code} {message}")
                    break
        self._set(system.choreographer, {"keepout_boxes": []})
        if aborted_any:
            summary.aborted_trajectories.append(traj.id)

    def _leg(self, traj, mode: str, leg: int, goal: Pose) -> LegOutcome:
        m, system = self.mission, self.system
        labels = {"trajectory": traj.id, "category": traj.category, "mode": mode, "leg": leg}
        self._event("leg_start", f"{traj.id} {mode} leg {leg}", **labels)
        fault = m.fault_for(traj.id, mode, leg)
        flying_since: float | None = None  # hazard faults count at_s from the start of the flight
        t_start = time.monotonic()
        gid = system.client.send_move([(goal.position, goal.orientation)])
        fault_on = False
        aborted, reason = False, ""
        code, message, values = -999, "no result", {}
        while True:
            try:
                code, message, values = system.client.wait_result(gid, timeout_s=0.1)
                break
            except TimeoutError:
                pass
            elapsed = time.monotonic() - t_start
            if fault is not None and fault.type == "hazard" and flying_since is None \
                    and system.choreographer.state.name == "CONTROLLING":
                flying_since = time.monotonic()
            if fault is not None and not fault_on and fault.type == "localization_loss" \
                    and elapsed * self.real_time_factor >= fault.at_s:
                self._inject_loss()
                fault_on = True
            if fault is not None and not fault_on and flying_since is not None \
                    and (time.monotonic() - flying_since) * self.real_time_factor >= fault.at_s:
                start = traj.legs(m.home)[leg][0].position
                self._inject_hazard(fault.position or tuple(0.5 * (np.asarray(start) + np.asarray(goal.position))))
                fault_on = True
            with self.telemetry.lock:
                lost = self.telemetry.lost
            if lost and m.abort_on_localization_loss and not aborted:
                aborted, reason = True, "localization confidence lost"
                system.client.cancel(gid)
            if elapsed > self.leg_timeout_s:
                aborted, reason = True, f"no motion result within {self.leg_timeout_s:g} s"
                system.client.cancel(gid)
                break
        if code in TOLERANCE_CODES and m.abort_on_tolerance_violation:
            aborted, reason = True, f"tracking tolerance violated: {message}"
        elif not aborted and code not in MOTION_SUCCESS:
            # a failed plan or validation leaves the robot short of the leg: the round trip is broken
            aborted, reason = True, f"motion failed ({code}): {message}"
        plan = plan_figures(values)
        outcome = LegOutcome(traj.id, traj.category, mode, leg, code, message, aborted, reason, plan,
                             time.monotonic() - t_start)
        if aborted:
            self._event("abort", reason, reason=reason, motion_response=code, **labels)
        # the plan goals of this leg by id: the analysis labels their statuses by it, not by arrival time
        self._event("leg_end", message, motion_response=code, motion_goal_id=str(gid),
                    plan_goal_ids=values.get("plan_goal_ids", ""), **labels)
        return outcome

    def _inject_hazard(self, position: Sequence[float]) -> None:
        """A hazard at ``position`` on mob/mapper/hazard (what Astrobee's mapper reports)."""
        from geometry_msgs.msg import PointStamped

        msg = PointStamped()
        msg.header.frame_id = "world"
        msg.header.stamp = self.system.client.get_clock().now().to_msg()
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in position)
        self._pub_hazard.publish(msg)

    def _inject_loss(self) -> None:
        """A lost-confidence region around the whole keep-in box: the next estimate is 'lost'."""
        keep = self.mission.environment.keep_in
        self._set(self.system.simulator, {"lost_regions": [*keep.lo.tolist(), *keep.hi.tolist()]})


#: slowdowns of the machine (load gauge time over its time at the session's start) from which the pushed
#: iteration limits are lowered, and the limits then: fewer SCP iterations and ADMM iterations per QP keep a
#: plan inside the choreographer's deadline on a loaded machine, at the cost of a less converged plan
DEGRADED_LIMITS = ((4.0, {"plan_max_iterations": 8, "plan_osqp_max_iter": 500}),
                   (2.0, {"plan_max_iterations": 12, "plan_osqp_max_iter": 1000}))


def degraded_limits(slowdown: float, pushed: dict[str, Any]) -> dict[str, Any]:
    """The plan_* limits to push instead of ``pushed``'s at ``slowdown`` (only those it lowers)."""
    for threshold, limits in DEGRADED_LIMITS:
        if slowdown >= threshold:
            return {k: v for k, v in limits.items() if k not in pushed or pushed[k] > v}
    return {}


def give_way_to_planner(increment: int) -> int:
    """Lower this process's CPU priority by ``increment`` (0: leave it) and return its niceness.

    The mission's own process holds the stand-ins for what in flight runs elsewhere (the simulator is the
    physics, the recorder and choreographer have their own processors' share), while the planner_scp node
    runs in a child started before this call, which keeps the old priority. On a small machine the stack's
    threads would otherwise take CPU from the plan that the choreographer's wall-clock deadline is timing;
    when they give way, sim time slips (the simulator's design) while the robot holds its pose."""
    return os.nice(increment) if increment > 0 else os.nice(0)


def run_mission_cli(args: argparse.Namespace) -> int:
    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        print(f"planner-scp mission: invalid mission file: {exc}", file=sys.stderr)
        return 2
    only = [s.strip() for s in args.only.split(",")] if args.only else None
    runner = MissionRunner(mission, bag_root=args.bag_root or "bags",
                           real_time_factor=getattr(args, "real_time_factor", None),
                           stack_niceness=STACK_NICENESS if getattr(args, "stack_niceness", None) is None
                           else args.stack_niceness)
    summary = runner.run(only)
    if args.report:
        from choreographer_sim.analysis.report import analyze

        analyze([summary.bag], args.report)
        print(f"report: {args.report}/report.html")
    return 0 if not summary.aborted_trajectories or mission.faults else 1


def main(argv: Sequence[str] | None = None) -> int:
    """``ros2 run planner_scp mission MISSION.yaml`` (ROS arguments after --ros-args are ignored)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    parser = argparse.ArgumentParser(prog="mission", description=__doc__.splitlines()[0])
    parser.add_argument("mission")
    parser.add_argument("--bag-root", default=None)
    parser.add_argument("--only", default=None)
    parser.add_argument("--report", default=None)
    parser.add_argument("--real-time-factor", type=float, default=None,
                        help="sim time per wall time (default: the mission file's, else 10)")
    return run_mission_cli(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
