"""The scripted session end to end through real rclpy nodes (loopback DDS), its bag, and the analysis."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from choreographer_sim.analysis.report import analyze
from choreographer_sim.mission_file import MissionError, load_mission, mission_from_dict
from choreographer_sim.ros.mission import MissionRunner
from planner_scp.scp.config import OsqpSettings

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / "test" / "data" / "short_mission_fault.yaml"


def _status_stats(bag: Path) -> dict[tuple[str, str], list[tuple[float, float]]]:
    """Independent of the analysis code: planner_scp statuses labelled by the mission leg whose leg_end
    names their goal, from rosbags; every leg that ends with a plan names one."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    statuses: dict[str, dict[str, str]] = {}
    owner: dict[str, tuple[str, str]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        conns = [c for c in reader.connections if c.topic in ("/mission/event", "/mob/planner_scp/plan/status")]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            kv = {v.key: v.value for v in msg.values}
            if conn.topic == "/mob/planner_scp/plan/status":
                statuses[kv["goal_id"]] = kv
            elif kv["event"] == "leg_end":
                owner.update({gid: (kv["category"], kv["mode"]) for gid in kv["plan_goal_ids"].split()})
    out: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for gid, label in owner.items():
        kv = statuses[gid]  # a named plan's status is in the bag
        if kv.get("response") == "1":
            out.setdefault(label, []).append((float(kv["qp_iterations"]), float(kv["newton_steps"])))
    return out


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp("mission")
    lines: list[str] = []
    summary = MissionRunner(load_mission(SHORT), bag_root=root / "bags", out=lines.append).run()
    return summary, lines, root


@pytest.mark.ros
def test_short_session_flies_aborts_and_continues(flown):
    summary, lines, _ = flown
    assert Path(summary.bag, "metadata.yaml").is_file()
    assert summary.aborted_trajectories == ["S1", "S2"]  # the injected localization loss, the injected hazard
    s2 = [leg for leg in summary.legs if leg.trajectory == "S2"]
    assert len(s2) == 4 and all(leg.response == 1 and not leg.aborted for leg in s2[:3])  # the session went on
    assert s2[3].response == -5 and s2[3].aborted and (s2[3].mode, s2[3].leg) == ("warm", 1)  # OBSTACLE_DETECTED
    aborted = [leg for leg in summary.legs if leg.aborted]
    assert len(aborted) == 2 and "localization" in aborted[0].reason and aborted[0].mode == "warm"
    assert any("ABORTED" in line and "recovery to HOME" in line for line in lines)
    assert lines[-1].startswith("mission short_fault:")
    # the dock lies 0.22 m from JEM keep-out 3: the undock flies as Astrobee's dock action does, unvalidated
    assert any(line.strip().startswith("undock: 1 ") for line in lines), lines[:3]
    assert any("cold leg 1/2" in line and "QP it" in line for line in lines)  # progress with plan figures


@pytest.mark.ros
def test_analysis_of_the_session_bag(flown, tmp_path):
    summary, _, _ = flown
    report = analyze([summary.bag], tmp_path / "report")
    for name in ("table1.md", "iterations.png", "paired.png", "report.html"):
        assert (tmp_path / "report" / name).stat().st_size > 1000 or name == "table1.md"
    assert list((tmp_path / "report" / "trajectories").glob("*.png"))
    stats = _status_stats(Path(summary.bag))
    rows = {(r["category"], r["mode"]): r for r in csv.DictReader((tmp_path / "report" / "table1.csv").open())}
    for key, values in stats.items():
        assert int(rows[key]["n"]) == len(values)
        assert float(rows[key]["mean_qp_iterations"]) == pytest.approx(np.mean([v[0] for v in values]))
        assert float(rows[key]["median_qp_iterations"]) == pytest.approx(np.median([v[0] for v in values]))
        assert float(rows[key]["mean_newton_steps"]) == pytest.approx(np.mean([v[1] for v in values]))
    assert int(rows[("Obs_Seen", "cold")]["n"]) == 2 and int(rows[("Obs_Seen", "warm")]["n"]) == 2
    # S1 warm leg 0 is aborted by the injected loss: its plan may or may not have finished first
    assert int(rows[("Trans+RotOnly", "cold")]["n"]) == 2 and int(rows[("Trans+RotOnly", "warm")]["n"]) <= 1
    assert report["aborted_legs"] == 2
    # tracking from each leg's own control window (sim time): every leg the choreographer reports SUCCESS
    # tracked within the nominal flight mode's tolerance_pos, and the error agrees with the one the
    # choreographer measured on the control feedback (estimate vs reference; no localization noise here)
    from choreographer_sim.analysis.flightlog import read_bags
    from choreographer_sim.analysis.report import leg_motion
    from choreographer_sim.codes import flight_modes

    tol = flight_modes("iss")["nominal"].tolerance_pos
    log = read_bags([summary.bag])
    track = json.loads((tmp_path / "report" / "tracking.json").read_text())
    good = [(row, leg) for row, leg in zip(track, log.legs) if row["motion_response"] == 1 and not row["aborted"]]
    assert len(good) >= 5 and all(row["flown_source"] == "/loc/truth/pose" for row, _ in good)
    for row, leg in good:
        assert row["samples"] > 10 and 0 <= row["position_error_max_m"] <= tol, row
        reported = float(leg_motion(log, leg).values["max_error_position"])
        assert abs(row["position_error_max_m"] - reported) < 0.005, (row, reported)
    # nothing the simulator published was lost on the way to the bag (the mission bounds its wall rates)
    lost = report["lost_messages"][summary.bag]
    for topic in ("/clock", "/loc/truth/pose", "/loc/pose", "/gnc/ekf", "/gnc/ctl/command", "/mob/motion/result"):
        assert lost[topic] == 0, (topic, lost)
    # /clock at the rate the mission asked of the simulator (session_start's clock_rate_hz): no tick missing
    start = next(values for _, event, values in log.events if event == "session_start")
    clock_period = 1.0 / float(start["clock_rate_hz"])
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([Path(summary.bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        conns = [c for c in reader.connections if c.topic == "/clock"]
        clock = np.array([(m := reader.deserialize(raw, c.msgtype)).clock.sec + 1e-9 * m.clock.nanosec
                          for c, _, raw in reader.messages(connections=conns)])
    assert clock.size > 100 and np.all(np.diff(clock) > 0) and np.max(np.diff(clock)) < 1.5 * clock_period, np.max(np.diff(clock))
    counts = report["topic_counts"]
    for topic in ("/loc/truth/pose", "/gnc/ekf", "/mob/motion/result", "/mission/event", "/rosout"):
        assert counts.get(topic, 0) > 0, topic


BASE = yaml.safe_load(SHORT.read_text())


@pytest.mark.parametrize("mutate,field", [
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["trajectories"][0].pop("waypoints"), "trajectories[0].waypoints"),
    (lambda d: d.pop("home"), "home"),
    (lambda d: d["trajectories"][1]["waypoints"][0].update(orientation=[0, 0, 0, 0]),
     "trajectories[1].waypoints[0].orientation"),
    (lambda d: d["trajectories"][0]["waypoints"][0].update(position=[30, 0, 0]), "trajectories[0].waypoints[0].position"),
    (lambda d: d["trajectories"][0].update(category="Flying"), "trajectories[0].category"),
    (lambda d: d["trajectories"][0].update(overrides={"warp": 9}), "trajectories[0].overrides.warp"),
    (lambda d: d["faults"][0].update(trajectory="nope"), "faults[0].trajectory"),
    (lambda d: d.update(modes={"cold": "cold", "fast": "nn"}), "modes.fast"),
    (lambda d: d.update(modes={"cold": "cold", "auto": "magic"}), "modes.auto"),
    (lambda d: d.update(real_time_factor=0), "real_time_factor"),
    (lambda d: d.update(real_time_factor="fast"), "real_time_factor"),
    (lambda d: d.update(adapt_to_load="yes"), "adapt_to_load"),
    (lambda d: d["faults"][0].update(mode="auto"), "faults[0].mode"),
])
def test_bad_mission_is_rejected_with_the_field(mutate, field):
    data = yaml.safe_load(SHORT.read_text())
    mutate(data)
    with pytest.raises(MissionError) as err:
        mission_from_dict(data)
    assert err.value.field == field


def test_the_stack_gives_way_to_the_planner_process_started_before_it():
    # in a process of its own (niceness cannot be raised back): the child keeps the old priority
    code = ("import os, subprocess, sys\n"
            "from choreographer_sim.ros.mission import give_way_to_planner\n"
            "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])\n"
            "base = os.nice(0)\n"
            "print(base, give_way_to_planner(0), give_way_to_planner(7), os.getpriority(os.PRIO_PROCESS, child.pid))\n"
            "child.kill()\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    base, unchanged, lowered, child = map(int, proc.stdout.split())
    assert unchanged == base and lowered == min(base + 7, 19) and child == base


@pytest.mark.parametrize("value", ["-3", "20", "high"])
def test_a_bad_stack_niceness_is_refused_naming_the_option(tmp_path, value):
    proc = subprocess.run([sys.executable, "-m", "planner_scp.cli", "mission", str(SHORT), "--bag-root",
                           str(tmp_path / "bags"), "--stack-niceness", value], capture_output=True, text=True,
                          timeout=120, check=False, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 2 and "--stack-niceness" in proc.stderr and value in proc.stderr
    assert not (tmp_path / "bags").exists()


def test_bad_mission_file_flies_nothing(tmp_path):
    bad = tmp_path / "bad.yaml"
    data = yaml.safe_load(SHORT.read_text())
    data["home"]["orientation"] = [0, 0, 0, 0]
    bad.write_text(yaml.safe_dump(data))
    proc = subprocess.run([sys.executable, "-m", "planner_scp.cli", "mission", str(bad), "--bag-root",
                           str(tmp_path / "bags")], capture_output=True, text=True, timeout=120, check=False,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 2 and "home.orientation" in proc.stderr
    assert not (tmp_path / "bags").exists()


def test_shipped_missions_validate():
    iss = load_mission(ROOT / "config" / "missions" / "iss_conops.yaml")
    assert len(iss.trajectories) == 18
    assert {t.category for t in iss.trajectories} == {"TransOnly", "Trans+RotOnly", "Obs_Seen", "Obs_OOD"}
    # the flight's settings: the 20 Hz grid, the three modes in flight order, real time x 10
    assert iss.defaults["time_step_s"] == 0.05 and "num_knots" not in iss.defaults
    assert list(iss.modes.items()) == [("cold", "cold"), ("warm", "nn"), ("auto", "auto")]
    assert iss.real_time_factor == 10.0 and iss.adapt_to_load
    coarse = load_mission(ROOT / "config" / "missions" / "iss_conops_coarse.yaml")
    assert coarse.defaults["time_step_s"] == 0.5 and [t.id for t in coarse.trajectories] == [t.id for t in iss.trajectories]
    granite = load_mission(ROOT / "config" / "missions" / "granite_session.yaml")
    assert granite.environment.planar


def test_modes_fly_in_flight_order_whatever_order_the_file_lists_them():
    data = yaml.safe_load(SHORT.read_text())
    data["modes"] = {"auto": "auto", "cold": "cold"}
    data.pop("faults", None)
    assert list(mission_from_dict(data).modes) == ["cold", "auto"]


def test_the_pushed_limits_fall_as_the_machine_slows_down():
    from choreographer_sim.load_gauge import LoadGauge
    from choreographer_sim.ros.mission import degraded_limits

    pushed = {"plan_max_iterations": 15, "plan_osqp_max_iter": 1000}
    assert degraded_limits(1.2, pushed) == {}
    assert degraded_limits(2.5, pushed) == {"plan_max_iterations": 12}  # 1000 is no higher than the limit
    assert degraded_limits(6.0, pushed) == {"plan_max_iterations": 8, "plan_osqp_max_iter": 500}
    assert degraded_limits(6.0, {"plan_max_iterations": 5}) == {"plan_osqp_max_iter": 500}  # never raises one
    with LoadGauge(repeats=1) as gauge:
        assert gauge.slowdown() == 1.0  # not calibrated: no claim
        gauge.calibrate()
        gauge.reference /= 10.0  # as if the machine had been ten times faster at the start
        assert gauge.slowdown() > 4.0


def test_unreadable_mission_and_zone_files_name_the_field(tmp_path):
    from choreographer_sim.zones import load_zones
    from planner_scp.core.errors import ProblemError

    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"\x80\x81 not text")
    with pytest.raises(MissionError, match="not a UTF-8 text file") as err:
        load_mission(bad)
    assert err.value.field == "mission"
    with pytest.raises(ProblemError, match="not a UTF-8 text file") as err2:
        load_zones(bad)
    assert err2.value.field == "zones_file"
    bad.write_text("- just\n- a list\n")
    with pytest.raises(MissionError, match="mapping"):
        load_mission(bad)


def test_a_trajectory_override_does_not_carry_over_to_the_next():
    from planner_scp.learning.runtime.warm_start import default_model_path, default_set_model_path

    runner = MissionRunner(load_mission(SHORT))
    first = runner._pushed({"osqp_max_iter": 500, "model_path": "runs/other", "max_iterations": 5}, "nn")
    assert (first["plan_osqp_max_iter"], first["plan_model_path"], first["plan_max_iterations"]) == (500, "runs/other", 5)
    # the next trajectory pushes the planner's defaults where the mission sets none and its own defaults
    # (max_iterations: 12) where it does: nothing of the first one stays in the choreographer
    second = runner._pushed({}, "cold")
    assert second["plan_osqp_max_iter"] == OsqpSettings().max_iter and second["plan_max_iterations"] == 12
    assert second["plan_osqp_max_iter"] != 500
    assert second["plan_osqp_eps_abs"] == 1e-4 and isinstance(second["plan_osqp_eps_abs"], float)
    assert second["plan_model_path"] == str(default_model_path())
    assert runner._pushed({}, "nn_set")["plan_model_path"] == str(default_set_model_path())
    assert set(second) == {f"plan_{k}" for k in ("time_step_s", "num_knots", "max_iterations", "osqp_max_iter",
                                                  "osqp_eps_abs", "osqp_eps_rel", "convergence_tolerance",
                                                  "initial_guess", "model_path")}


def test_the_warm_start_goes_around_the_box_of_every_obs_seen_leg_of_the_flight_session():
    """Issue 19, item 4: on each Obs_Seen trajectory's outbound leg of the shipped session (flight grid), the
    shipped detector calls the problem in distribution and the nn guess that reaches the solver (after the
    guess path) keeps clear of the box where the cold straight line goes through it."""
    from planner_scp.core.problem import PlanProblem, State
    from planner_scp.guesses.resolve import resolve_guess
    from planner_scp.learning.runtime.ood import default_detector

    mission = load_mission(ROOT / "config" / "missions" / "iss_conops.yaml")
    detector = default_detector()
    assert detector is not None
    legs = 0
    for trajectory in mission.trajectories:
        if trajectory.category != "Obs_Seen":
            continue
        (a, b), *_ = trajectory.legs(mission.home)
        problem = PlanProblem.create(mission.environment, State(np.array(a.position), np.array(a.orientation)),
                                     State(np.array(b.position), np.array(b.orientation)),
                                     obstacles=trajectory.obstacles, time_step_s=mission.defaults["time_step_s"])
        assert not detector.is_ood(problem), trajectory.id

        clear = {}
        for kind in ("cold", "nn"):
            guess, _ = resolve_guess(kind, problem)
            clear[kind] = min(float(np.min(box.signed_distance(guess.x[:, :3])[0])) for box in trajectory.obstacles)
        cold, nn = clear["cold"], clear["nn"]
        assert cold < 0.0, (trajectory.id, cold)  # the straight line crosses the box
        assert nn > 0.0 and nn > cold + 0.1, (trajectory.id, cold, nn)
        legs += 1
    assert legs >= 4
