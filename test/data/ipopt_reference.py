"""Writes ``ipopt_reference.json``: the stored-solution regression problem of ``test/scp/test_gusto.py``
solved by the CasADi + IPOPT peer (``bench/ipopt_peer.py``: the same discretisation, true Euclidean
norms, the problem's own goal ball), from the cold guess. The test compares GuSTO's cost with this
optimum, not with a value GuSTO once produced.

    .venv/bin/python test/data/ipopt_reference.py     # needs the ``peer`` extra (casadi)
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

#: the problem (ISS, a box across the straight line, a quarter turn about z)
PROBLEM = {"environment": "iss", "start": [10.9, -8.0, 4.85], "goal": [10.9, -6.0, 4.85],
           "goal_rotation_axis": [0.0, 0.0, 1.0], "goal_rotation_angle": math.pi / 2,
           "obstacles": [[[10.7, -7.2, 4.6], [11.1, -6.8, 5.1]]], "num_knots": 50}


def build(spec: dict):
    """The PlanProblem of ``spec`` (the ``problem`` entry of the JSON file)."""
    import numpy as np

    from planner_scp.core.problem import Box, PlanProblem, State
    from planner_scp.core.quaternion import from_axis_angle
    from planner_scp.files.environment import load_environment

    env = load_environment(spec["environment"])
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    q1 = from_axis_angle(np.asarray(spec["goal_rotation_axis"], float), float(spec["goal_rotation_angle"]))
    return PlanProblem.create(env, State(np.asarray(spec["start"], float), q0),
                              State(np.asarray(spec["goal"], float), q1),
                              [Box(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in spec["obstacles"]],
                              num_knots=int(spec["num_knots"]))


def main() -> int:
    import ipopt_peer

    res = ipopt_peer.solve(build(PROBLEM))
    assert res.success and res.feasible, (res.status, res.failures)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT,
                            check=False).stdout.strip()
    out = {"what": "CasADi + IPOPT optimum of the problem below (bench/ipopt_peer.py, cold start, goal ball)",
           "command": ".venv/bin/python test/data/ipopt_reference.py", "commit": commit,
           "problem": PROBLEM, "ipopt_status": res.status, "cost": res.cost,
           "positions": [[round(float(v), 6) for v in row] for row in res.trajectory.x[:, :3]]}
    rows = out.pop("positions")
    text = json.dumps(out, indent=1)[:-2] + ',\n "positions": [\n' + ",\n".join(f"  {json.dumps(r)}" for r in rows)
    (HERE / "ipopt_reference.json").write_text(text + "\n ]\n}\n")
    print(f"IPOPT {res.status}: cost {res.cost:.7g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
