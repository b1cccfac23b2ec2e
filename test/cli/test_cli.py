"""`planner-scp solve` through its public entry point."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "planner_scp.cli", *args], capture_output=True, text=True, check=False,
                          cwd=cwd or ROOT, timeout=300, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_solve_writes_solution_file(tmp_path):
    out = tmp_path / "sol.json"
    proc = _cli("solve", "config/problems/iss_obstacle.yaml", "-o", str(out), "--num-knots", "30",
                "--set", "max_iterations=15", "--set", "osqp_eps_abs=1e-4")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("solved:")
    sol = json.loads(out.read_text())
    assert out.stat().st_mode & 0o777 == 0o644  # an ordinary file, not mkstemp's private 0600
    assert not list(tmp_path.glob(".*.tmp"))
    assert sol["status"] == "solved" and sol["initial_guess"] == "cold"
    assert len(sol["t"]) == 31 and len(sol["x"]) == 31 and len(sol["x"][0]) == 13 and len(sol["u"]) == 30
    assert sol["qp_iterations"] >= sol["scp_iterations"] >= 1
    split = sol["solve_time_split_s"]
    assert abs(split["qp_solver"] + split["python"] - sol["solve_time_s"]) < 1e-6
    assert sol["robot_radius"] == 0.26 and sol["clearance"] == 0.05
    assert set(sol["goal_tolerance"]) == {"position", "attitude"}
    assert {"keep_out", "speed", "force", "goal_attitude", "dynamics_position"} <= set(sol["violations"])
    assert sol["limits"]["v_max"] == 0.2


def test_invalid_input_is_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("environment: iss\nstart: {position: [10.9, -8, 4.8], orientation: [0, 0, 0, 3]}\n"
                   "goal: {position: [11, -7, 5], orientation: [0, 0, 0, 1]}\n")
    proc = _cli("solve", str(bad))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "start.orientation" in lines[0] and "Traceback" not in proc.stderr
    proc = _cli("solve", "config/problems/iss_translation.yaml", "--set", "warp_drive=1")
    assert proc.returncode == 2 and "--set.warp_drive" in proc.stderr
    proc = _cli("solve", "config/problems/iss_translation.yaml", "--set", "max_iterations=1e-3")
    assert proc.returncode == 2 and "--set.max_iterations" in proc.stderr and "integer" in proc.stderr
    proc = _cli("solve", str(tmp_path / "nope.yaml"))
    assert proc.returncode == 2 and "cannot read" in proc.stderr


def test_a_problem_re_solved_from_its_own_solution_file_needs_one_qp(tmp_path):
    """`--initial-guess SOLUTION.json`: the round trip converges at once; another N resamples the file."""
    out = tmp_path / "sol.json"
    assert _cli("solve", "config/problems/iss_obstacle.yaml", "-o", str(out)).returncode == 0
    cold = json.loads(out.read_text())
    again = tmp_path / "again.json"
    proc = _cli("solve", "config/problems/iss_obstacle.yaml", "--initial-guess", str(out), "-o", str(again))
    assert proc.returncode == 0, proc.stderr
    warm = json.loads(again.read_text())
    assert warm["initial_guess"] == "given" and warm["scp_iterations"] <= 2
    assert warm["qp_iterations"] <= max(0.1 * cold["qp_iterations"], 150)
    assert abs(warm["cost"] - cold["cost"]) <= 0.01 * cold["cost"]
    finer = _cli("solve", "config/problems/iss_obstacle.yaml", "--initial-guess", str(out), "--num-knots", "120")
    assert finer.returncode == 0 and finer.stdout.startswith("solved:"), finer.stderr
    missing = _cli("solve", "config/problems/iss_obstacle.yaml", "--initial-guess", str(tmp_path / "none.json"))
    assert missing.returncode == 2 and "initial_guess" in missing.stderr and "Traceback" not in missing.stderr
