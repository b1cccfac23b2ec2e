"""Fault injection over real rclpy (issue 7): the system survives a planner crash, solver failures and CPU load.

* (a) The planner_scp node runs as its own process next to a SimSystem without planner; it is killed
  with SIGKILL while it solves a slow plan. The choreographer's watchdog reports PLAN_FAILED within
  ``timeout_plan_response`` (plus slack), and the next MOVE with the trapezoidal planner flies.
* (b) Solver limits: ``plan_max_iterations = 1`` pushed through the choreographer, and an impossible
  fixed horizon set on the planner, both end in NO_PATH_EXISTS (-6) with the reason in the planner's
  message, PLAN_FAILED from the choreographer, and no segment flown (the robot did not move).
* (c) CPU contention: two busy-loop processes load both cores; with the paper's remedy, dynamic
  limits pushed through the choreographer (few SCP iterations, a coarse time step), the plan finishes
  inside the deadline. The heavy default (N = 300, 20 SCP iterations) under the same load is measured
  and printed, not asserted (it depends on what else the machine runs).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fakes import BLOCKING_PLANNER
from ros_helpers import hard_timeout, make_collector, wait_for

from choreographer_sim.codes import MotionResponse
from choreographer_sim.ros.system import SimSystem, to_parameters
from planner_scp.ros.env import loopback_environment, reserve_domain_id

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
START = (10.9, -7.0, 4.9)
GOAL = ((11.2, -6.8, 5.0), (0.0, 0.0, 0.258819, 0.9659258))
FAR_GOAL = ((11.4, -6.0, 5.2), (0.0, 0.0, 0.258819, 0.9659258))
FAST_SIM = {"real_time_factor": 20.0, "telemetry_rate_hz": 10.0}
DOUBLES = {"timeout_plan_deadline": "double", "timeout_plan_response": "double", "plan_time_step_s": "double"}


def _moved(system: SimSystem) -> float:
    return float(np.linalg.norm(system.simulator.truth()[0:3] - np.asarray(START)))


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)


def _planner_process(domain_id: int, blocking: bool = False) -> subprocess.Popen:
    """planner_scp in its own process; ``blocking``: every plan waits until the node stops it (a plan
    that is certainly still running when the test acts, whatever the machine's speed)."""
    env = loopback_environment(domain_id)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = ["-c", BLOCKING_PLANNER] if blocking else ["-m", "planner_scp.ros.node"]
    return subprocess.Popen([sys.executable, *cmd, "--ros-args", "-p", "num_knots:=30"], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_planner_killed_mid_plan_fails_the_plan_within_the_watchdog_and_the_system_goes_on():
    watchdog = 3.0  # six of the planner's 2 Hz feedback periods
    with hard_timeout(80), reserve_domain_id() as lease:
        planner = _planner_process(lease.domain_id, blocking=True)
        try:
            chor = {"timeout_plan_deadline": 60.0, "timeout_plan_response": watchdog}
            with SimSystem(domain_id=lease.domain_id, with_planner=False, record=False,
                           choreographer_params=chor, simulator_params=FAST_SIM) as system:
                system.wait_ready(timeout_s=40.0, planners=["scp", "trapezoidal"])
                goal = system.client.send_move([FAR_GOAL])
                # mid-plan: the request went out and the planner has been heard (feedback) since;
                # its plan cannot finish, so it is still running when the kill lands
                wait_for(lambda: _waiting_since(system), 20.0, "the plan request to go out")
                sent = _waiting_since(system)
                wait_for(lambda: _waiting_since(system) > sent, 20.0, "planner feedback while solving")
                assert planner.poll() is None, "the planner process ended before the kill"
                planner.send_signal(signal.SIGKILL)
                killed_at = time.monotonic()
                code, message, _ = system.client.wait_result(goal, timeout_s=10 * watchdog)
                after_kill = time.monotonic() - killed_at
                assert code == MotionResponse.PLAN_FAILED, message
                assert "watchdog" in message, message
                assert _moved(system) < 1e-3  # nothing flew
                print(f"\nplanner SIGKILL mid-plan: PLAN_FAILED {after_kill:.2f} s after the kill: {message}")
                # the system goes on: the next MOVE with the trapezoidal planner succeeds
                assert system.choreographer.set_parameters(to_parameters({"planner": "trapezoidal"}))[0].successful
                code2, message2, values2 = system.move([GOAL], timeout_s=40)
                assert code2 == MotionResponse.SUCCESS, (message2, values2)
                assert values2["planner"] == "trapezoidal"
        finally:
            _stop(planner)
        assert planner.returncode == -signal.SIGKILL


def test_a_stopped_planner_unregisters_and_a_restarted_one_is_planned_with_again():
    """SIGTERM: the node unregisters (empty value on mob/planner/register) and the choreographer refuses
    to plan with it; restarted, it registers again and plans; SIGKILLed (no unregistration) and
    restarted, it is planned with again too. Each restart is awaited by its registration message (a
    process start can take long on a loaded machine); the plan follows at once, while DDS may still
    hold the killed process's endpoints (the choreographer resends its parameter request)."""
    from diagnostic_msgs.msg import KeyValue

    from planner_scp.ros.interface import REGISTER_TOPIC
    from planner_scp.ros.qos import LATCHED_SUB

    with hard_timeout(400), reserve_domain_id() as lease:
        planner = _planner_process(lease.domain_id)
        try:
            chor = {"timeout_plan_deadline": 60.0, "timeout_plan_response": 30.0, "timeout_plan_connected": 30.0}
            with SimSystem(domain_id=lease.domain_id, with_planner=False, record=False,
                           choreographer_params=chor, simulator_params=FAST_SIM) as system:
                c = system.choreographer
                reg = system.runtime.add(make_collector(system.runtime.context,
                                                        {REGISTER_TOPIC: (KeyValue, LATCHED_SUB)}, "reg_collector"))

                def registrations() -> int:
                    return sum(1 for m in reg.get(REGISTER_TOPIC) if m.key == "scp" and m.value)

                system.wait_ready(timeout_s=120.0, planners=["scp", "trapezoidal"])
                assert system.move([GOAL], timeout_s=60)[0] == MotionResponse.SUCCESS
                planner.send_signal(signal.SIGTERM)
                assert planner.wait(30) == 0
                wait_for(lambda: "scp" not in c.registered_planners(), 10.0, "the planner to unregister")
                code, message, _ = system.move([((START), (0.0, 0.0, 0.0, 1.0))], timeout_s=20)
                assert code == MotionResponse.PLAN_FAILED and "planner 'scp' is not registered" in message, message
                for how in ("after SIGTERM", "after SIGKILL"):
                    before = registrations()
                    planner = _planner_process(lease.domain_id)
                    # the collector and the choreographer take the message in their own callbacks, in either order
                    wait_for(lambda n=before: registrations() > n and "scp" in c.registered_planners(), 120.0,
                             f"the restarted planner ({how}) to register with the choreographer")
                    target = (START, (0.0, 0.0, 0.0, 1.0)) if _moved(system) > 0.01 else GOAL
                    code, message, values = system.move([target], timeout_s=90)
                    assert code == MotionResponse.SUCCESS and values["planner"] == "scp", (how, message, values)
                    if how == "after SIGTERM":
                        planner.send_signal(signal.SIGKILL)
                        planner.wait(10)
        finally:
            _stop(planner)


def _waiting_since(system: SimSystem) -> float:
    """When the choreographer last heard the planner on the plan it waits for (0.0 when not waiting)."""
    m = system.choreographer._motion
    return m.plan_last_heard if m is not None and m.plan_phase == "waiting" else 0.0


def test_solver_limits_report_the_reason_and_fly_nothing():
    with (hard_timeout(80), reserve_domain_id() as lease,
          SimSystem(domain_id=lease.domain_id, record=False, planner_params={"num_knots": 30},
                    choreographer_params={"plan_max_iterations": 1}, simulator_params=FAST_SIM) as system):
        system.wait_ready()
        code, message, values = system.move([FAR_GOAL], timeout_s=40)
        assert code == MotionResponse.PLAN_FAILED, message
        assert values.get("plan_response") == "-6" and values.get("plan_response_name") == "NO_PATH_EXISTS", values
        assert "max_iterations" in values.get("plan_message", ""), values
        assert "NO_PATH_EXISTS" in message and "max_iterations" in message
        assert system.planner.get_parameter("max_iterations").value == 1  # pushed by the choreographer
        assert _moved(system) < 1e-3
        # an impossible horizon: 1 s for a 1 m move at 0.0175 m/s^2 (the planner's own parameters)
        results = system.choreographer.set_parameters(to_parameters({"plan_max_iterations": 20}))
        assert all(r.successful for r in results)
        results = system.planner.set_parameters(to_parameters({"horizon_rule": "fixed", "horizon_s": 1.0},
                                                              {"horizon_s": "double"}))
        assert all(r.successful for r in results), [r.reason for r in results]
        code, message, values = system.move([FAR_GOAL], timeout_s=40)
        assert code == MotionResponse.PLAN_FAILED, message
        assert values.get("plan_response") == "-6", values
        reason = values.get("plan_message", "")
        assert any(w in reason for w in ("infeasible", "max_iterations", "failed")), reason
        assert _moved(system) < 1e-3
        print(f"\nmax_iterations=1 and horizon 1 s: PLAN_FAILED, planner said: {reason}")


def _busy_loops(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def test_cpu_contention_dynamic_limits_keep_the_plan_inside_the_deadline():
    deadline = 6.0
    heavy = {"plan_num_knots": 300, "plan_max_iterations": 20}
    remedy = {"plan_num_knots": 0, "plan_time_step_s": 0.5, "plan_max_iterations": 8}
    load: list[subprocess.Popen] = []
    with (hard_timeout(85), reserve_domain_id() as lease,
          SimSystem(domain_id=lease.domain_id, record=False,
                    choreographer_params={"timeout_plan_deadline": deadline, "timeout_plan_response": deadline},
                    simulator_params={"real_time_factor": 50.0, "telemetry_rate_hz": 5.0}) as system):
        system.wait_ready()
        try:
            load = _busy_loops(os.cpu_count() or 2)
            time.sleep(0.5)
            # heavy defaults under load: measured (usually a deadline miss on 2 loaded cores)
            assert all(r.successful for r in system.choreographer.set_parameters(to_parameters(heavy, DOUBLES)))
            t0 = time.monotonic()
            code_h, message_h, values_h = system.move([FAR_GOAL], timeout_s=deadline + 20)
            heavy_s = time.monotonic() - t0
            wait_for(lambda: not system.planner.busy, 20.0, "the planner to drop the heavy goal")
            if code_h == MotionResponse.SUCCESS:  # it flew: go back so that the remedy plans the same move
                assert system.choreographer.set_parameters(to_parameters({"planner": "trapezoidal"}))[0].successful
                assert system.move([((START), (0.0, 0.0, 0.0, 1.0))], timeout_s=40)[0] == MotionResponse.SUCCESS
                assert system.choreographer.set_parameters(to_parameters({"planner": "scp"}))[0].successful
            # the remedy: coarse time step, few SCP iterations, pushed through the choreographer
            assert all(r.successful for r in system.choreographer.set_parameters(to_parameters(remedy, DOUBLES)))
            code_r, message_r, values_r = system.move([FAR_GOAL], timeout_s=deadline + 60)
        finally:
            for p in load:
                _stop(p)
        assert code_r == MotionResponse.SUCCESS, (message_r, values_r)
        plan_r = float(values_r["plan_wall_s"])
        assert plan_r < deadline
        heavy_plan = values_h.get("plan_wall_s", "") or f">= {heavy_s:.2f} (whole motion)"
        print(f"\nCPU load on {len(load)} cores, deadline {deadline:g} s: heavy defaults (N=300, 20 SCP it.) -> "
              f"{MotionResponse(code_h).name} in {heavy_s:.2f} s (plan {heavy_plan}): {message_h[:100]}; "
              f"remedy (dt=0.5 s, N={values_r.get('plan_num_knots')}, 8 SCP it.) -> plan in {plan_r:.2f} s")
