"""Count the fuzz cases: the node fuzzing client's goals and the hypothesis problem-file strategies.

Re-runs the generators the fuzz tests use, a fixed number of times, and counts outcomes:

* ``node_goals``: ``test/test_fuzz_node.py::_cases`` (NaN/inf/huge coordinates, zero and non-unit
  quaternions, wrong frames, 0/1 poses, valid goals), seeded, published to a real planner_scp node
  (loopback DDS, N = 20) one at a time; statuses by Plan response code; a case without a status
  within 30 s counts as a hang, one with an undocumented code as a crash;
* ``problem_dicts``: the hypothesis strategy ``problem_dicts`` of ``test/test_fuzz_problem_files.py``
  into ``problem_from_dict``: loaded / ProblemError naming a field / any other exception (crash);
* ``file_bytes``: arbitrary bytes as a problem file into ``load_problem``;
* ``solver_overrides``: arbitrary ``solver:`` mappings into ``GustoConfig.with_overrides``;
* ``planner_parameter_updates`` / ``choreographer_parameter_updates``: arbitrary ROS-typed values for the
  nodes' parameters into their validators (an accepted planner set must also build its settings and solver config);
* ``plan_calls``: ``plan()`` on sampled problems with random small iteration limits (status by value);
* ``parameter_service``: fuzzed requests to the node's SetParameters services (``test/ros/test_fuzz_services.py``:
  every ROS type, out-of-range values, unknown names; each checked against the documented rule);
* ``goal_bursts``: 200 and 1,000 goals back to back; goals the node saw, statuses, DDS drops.

    nice -n 10 .venv/bin/python bench/fuzz_summary.py --node-goals 200 --examples 400 -o bench/results/fuzz.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
for _tests in ("test", "test/ros", "test/files"):  # ros_helpers, test_fuzz_node/_services, test_fuzz_problem_files
    sys.path.insert(0, str(ROOT / _tests))

import ros_helpers  # noqa: F401  (loopback DDS for this process before rclpy loads)


def node_goals(n: int, seed: int) -> dict[str, Any]:
    """``n`` fuzzed goals through a real planner node: statuses by code, hangs, undocumented codes."""
    import numpy as np
    from ros_helpers import GOAL, START
    from test_fuzz_node import DOCUMENTED, _cases
    from test_planner_node import Harness

    from planner_scp.ros.env import reserve_domain_id
    from planner_scp.ros.runtime import RosRuntime

    codes: Counter[str] = Counter()
    hangs = undocumented = 0
    with reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, num_knots=20)
        for poses, frame in _cases(np.random.default_rng(seed), n):
            gid = h.send(poses, frame)
            try:
                st = h.status(gid, timeout_s=30)
            except AssertionError:
                hangs += 1
                continue
            code = int(st["response"])
            codes[f"{code} {st.get('response_name', '')}"] += 1
            undocumented += code not in DOCUMENTED
        final = h.status(h.send([START, GOAL]), timeout_s=30)
    return {"cases": n, "statuses": dict(sorted(codes.items())), "hangs": hangs, "undocumented_codes": undocumented,
            "plans_correctly_afterwards": final["response"] == "1"}


def parameter_service(n: int, seed: int) -> dict[str, Any]:
    """``n`` fuzzed SetParameters requests (and n/10 atomic ones) to a real planner node, each checked
    against the documented rule by ``test/ros/test_fuzz_services.py::fuzz_parameters``; then a plan."""
    from ros_helpers import GOAL, START
    from test_fuzz_services import SANE, fuzz_parameters
    from test_planner_node import Harness

    from planner_scp.ros.env import reserve_domain_id
    from planner_scp.ros.runtime import RosRuntime

    with reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, **SANE)
        outcomes = fuzz_parameters(h, cases=n, seed=seed)
        st, seg = h.answer(h.send([START, GOAL]), timeout_s=30)
    return {"cases": n + max(1, n // 10), **dict(outcomes),
            "plans_correctly_afterwards": st["response"] == "1" and seg is not None}


def goal_bursts(sizes: list[int]) -> dict[str, Any]:
    """Bursts of goals published back to back to a counting node (``test_fuzz_services.goal_burst``)."""
    from test_fuzz_services import goal_burst

    from planner_scp.ros.env import reserve_domain_id

    out: dict[str, Any] = {"cases": sum(sizes)}
    for n in sizes:
        with reserve_domain_id() as lease:
            out[f"burst_{n}"] = goal_burst(n, lease.domain_id)
    return out


def hypothesis_counts(examples: int) -> dict[str, Any]:
    """The problem-file, file-bytes and override strategies, ``examples`` draws each (fixed seed)."""
    from hypothesis import HealthCheck, given, seed, settings
    from hypothesis import strategies as st
    from test_fuzz_problem_files import junk, problem_dicts

    from planner_scp.core.errors import ProblemError
    from planner_scp.files.problem_file import load_problem, problem_from_dict
    from planner_scp.scp.config import GustoConfig

    out: dict[str, Any] = {}
    cfg = settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck))

    def counter(name: str) -> Counter[str]:
        c: Counter[str] = Counter()
        out[name] = c
        return c

    c1 = counter("problem_dicts")

    @seed(7)
    @cfg
    @given(problem_dicts)
    def dicts(data: Any) -> None:
        try:
            problem_from_dict(data)
            c1["loaded"] += 1
        except ProblemError as exc:
            c1["problem_error_named_field" if exc.field and str(exc).startswith(exc.field) else "problem_error_unnamed"] += 1
        except Exception as exc:  # noqa: BLE001 - counted as a crash
            c1[f"crash {type(exc).__name__}"] += 1

    c2 = counter("file_bytes")
    tmp = Path(tempfile.mkdtemp(prefix="fuzz_summary_"))

    @seed(7)
    @cfg
    @given(st.binary(max_size=200))
    def blobs(blob: bytes) -> None:
        path = tmp / "p.yaml"
        path.write_bytes(blob)
        try:
            load_problem(path)
            c2["loaded"] += 1
        except ProblemError:
            c2["problem_error"] += 1
        except Exception as exc:  # noqa: BLE001
            c2[f"crash {type(exc).__name__}"] += 1

    c3 = counter("solver_overrides")

    @seed(7)
    @cfg
    @given(st.dictionaries(st.sampled_from(["max_iterations", "rho_0", "rho_1", "beta_fail", "penalty_init",
                                            "osqp_eps_abs", "osqp_polish", "time_limit_s", "nonsense"]), junk,
                           max_size=3))
    def overrides(values: dict) -> None:
        try:
            GustoConfig().with_overrides(values, field_prefix="solver")
            c3["accepted"] += 1
        except ProblemError:
            c3["problem_error"] += 1
        except Exception as exc:  # noqa: BLE001
            c3[f"crash {type(exc).__name__}"] += 1

    from choreographer_sim import motion
    from planner_scp.ros import params as param_schema

    ros_values = st.one_of(st.booleans(), st.integers(-10**7, 10**7), st.floats(allow_nan=True, allow_infinity=True),
                           st.text(max_size=8), st.sampled_from(["cold", "nn", "auto", "fixed", "iss", "granite", ""]),
                           st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7))
    c4 = counter("planner_parameter_updates")

    @seed(7)
    @cfg
    @given(st.dictionaries(st.sampled_from([*param_schema.PARAMETERS, "nonsense"]), ros_values, min_size=1, max_size=3))
    def planner_params(values: dict) -> None:
        try:
            reasons = [r for n, v in values.items() if (r := param_schema.validate_parameter(n, v))]
            if reasons:
                c4["rejected_with_reason"] += 1
                return
            param_schema.PlannerSettings.from_parameters(values).gusto_config()  # an accepted set must plan
            c4["accepted"] += 1
        except ProblemError:
            c4["rejected_by_settings"] += 1
        except Exception as exc:  # noqa: BLE001
            c4[f"crash {type(exc).__name__}"] += 1

    c5 = counter("choreographer_parameter_updates")

    @seed(7)
    @cfg
    @given(st.sampled_from([*motion.PARAMETERS, "nonsense"]), ros_values)
    def chor_params(name: str, value: Any) -> None:
        try:
            c5["accepted" if motion.validate_parameter(name, value) is None else "rejected_with_reason"] += 1
        except Exception as exc:  # noqa: BLE001
            c5[f"crash {type(exc).__name__}"] += 1

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dicts()
        blobs()
        overrides()
        planner_params()
        chor_params()
    return {k: dict(sorted(v.items())) for k, v in out.items()}


def plan_calls(n: int, seed0: int) -> dict[str, Any]:
    """``plan()`` on ``n`` sampled problems (as test_plan_never_raises_on_valid_problems)."""
    import numpy as np

    from planner_scp.learning.offline.sampler import CATEGORIES, sample_problem
    from planner_scp.scp.config import GustoConfig
    from planner_scp.scp.gusto import plan

    c: Counter[str] = Counter()
    for i in range(n):
        s = seed0 + i
        rng = np.random.default_rng(s)
        env = ["iss", "granite"][int(rng.integers(2))]
        try:
            sample = sample_problem(env, CATEGORIES[int(rng.integers(4))], s, 0, num_knots=int(rng.integers(8, 20)))
            res = plan(sample.problem, GustoConfig(max_iterations=int(rng.integers(1, 6))))
            ok = res.trajectory is not None and res.trajectory.is_finite()
            c[res.status.value if ok else f"{res.status.value} (non-finite trajectory)"] += 1
        except Exception as exc:  # noqa: BLE001
            c[f"crash {type(exc).__name__}"] += 1
    return {"cases": n, "statuses": dict(sorted(c.items()))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--node-goals", type=int, default=200)
    ap.add_argument("--parameter-requests", type=int, default=300, help="fuzzed SetParameters requests")
    ap.add_argument("--examples", type=int, default=400, help="hypothesis examples per strategy")
    ap.add_argument("--plans", type=int, default=20, help="plan() calls on sampled problems")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("-o", "--output", default="bench/results/fuzz.json")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    r: dict[str, Any] = {"node_goals": node_goals(args.node_goals, args.seed),
                         "parameter_service": parameter_service(args.parameter_requests, args.seed),
                         "goal_bursts": goal_bursts([200, 1000])}
    r.update(hypothesis_counts(args.examples))
    r["plan_calls"] = plan_calls(args.plans, args.seed)
    groups = {k: v for k, v in r.items() if isinstance(v, dict)}
    tried = sum(v["cases"] if "cases" in v else sum(v.values()) for v in groups.values())
    crashes = sum(n for v in groups.values() for k, n in (v.get("statuses", v)).items() if k.startswith("crash"))
    crashes += r["node_goals"]["undocumented_codes"]
    r["total_cases"] = tried
    r["crashes"] = crashes
    r["hangs"] = r["node_goals"]["hangs"]
    r["wall_s"] = round(time.monotonic() - t0, 1)
    r["command"] = "nice -n 10 .venv/bin/python bench/fuzz_summary.py " + " ".join(
        argv if argv is not None else sys.argv[1:])
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=2) + "\n")
    print(json.dumps(r, indent=1))
    return 0 if crashes == 0 and r["hangs"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
