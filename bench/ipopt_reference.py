"""Writes ``test/data/ipopt_reference.json``: the problem of ``test/scp/test_gusto.py``'s stored-solution
regression (in the problem-file format) and its CasADi + IPOPT optimum (``ipopt_peer.py``: the same
discretisation, true Euclidean norms, the problem's own goal ball, from the cold guess). The test
compares GuSTO's cost and path with this optimum, not with a value GuSTO once produced.

    .venv/bin/python bench/ipopt_reference.py     # needs the ``peer`` extra (casadi)
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]
OUT = ROOT / "test" / "data" / "ipopt_reference.json"

#: ISS, a box across the straight line, a quarter turn about z (the goal quaternion)
PROBLEM = {"environment": "iss",
           "start": {"position": [10.9, -8.0, 4.85], "orientation": [0.0, 0.0, 0.0, 1.0]},
           "goal": {"position": [10.9, -6.0, 4.85], "orientation": [0.0, 0.0, 0.7071067811865475, 0.7071067811865476]},
           "obstacles": [{"min": [10.7, -7.2, 4.6], "max": [11.1, -6.8, 5.1]}], "num_knots": 50}


def main() -> int:
    import ipopt_peer

    from planner_scp.files.problem_file import problem_from_dict

    res = ipopt_peer.solve(problem_from_dict(PROBLEM))
    assert res.success and res.feasible, (res.status, res.failures)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT,
                            check=False).stdout.strip()
    head = {"what": "CasADi + IPOPT optimum of the problem below (bench/ipopt_peer.py, cold start, goal ball)",
            "command": ".venv/bin/python bench/ipopt_reference.py", "commit": commit,
            "problem": PROBLEM, "ipopt_status": res.status, "cost": res.cost}
    rows = ",\n".join(f"  {json.dumps([round(float(v), 6) for v in r])}" for r in res.trajectory.x[:, :3])
    OUT.write_text(json.dumps(head, indent=1)[:-2] + ',\n "positions": [\n' + rows + "\n ]\n}\n")
    print(f"IPOPT {res.status}: cost {res.cost:.7g} -> {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
