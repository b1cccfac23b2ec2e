"""planner_scp node end-to-end latency vs the in-process solve of the same problems.

For each seeded problem (learning sampler, ISS, TransOnly / Trans+RotOnly / Obs_Seen, N = 100):

* **in-process**: ``gusto.plan`` on the exact problem the node builds (``node_logic.build_problem``
  from the same request, settings and zones), wall time around the call;
* **node**: the ``planner_scp`` node in its own process (``python -m planner_scp.ros.node``, loopback
  DDS, private domain), the obstacle sent as a ``mob/mapper/zones`` virtual obstacle, the request
  published as a ``nav_msgs/Path``; latency = goal published -> both the result segment and the
  status received by this process.

The two alternate per problem and repetition, so machine load hits both alike. Overhead =
latency - in-process solve time (paired, per problem: medians over repetitions); it is also split
into node-internal work (status ``node_time_s`` - ``solve_time_s``: problem building, guess,
segment and message conversion) and transport (latency - ``node_time_s``). Bar: median overhead
under 5 % of the in-process plan time.

    PYTHONPATH=. .venv/bin/python bench/bench_node.py --per-category 3 --reps 2 -o bench/node_latency.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "bench"))  # readme_sections, also when imported as a module (tests)
# the same threading for both sides: the node process inherits this environment
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from planner_scp.ros.env import configure_loopback, loopback_environment, reserve_domain_id

configure_loopback(0, export_domain=False)

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from nav_msgs.msg import Path as PathMsg
from readme_sections import replace_section
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from planner_scp.learning.offline.sampler import sample_problem
from planner_scp.ros import convert as rc
from planner_scp.ros.interface import ZONES_TOPIC, plan_topic
from planner_scp.ros.params import PlannerSettings
from planner_scp.ros.qos import LATCHED, LATCHED_SUB, RELIABLE
from planner_scp.ros.requests import Zones, build_problem
from planner_scp.ros.runtime import RosRuntime
from planner_scp.scp.gusto import plan

CATEGORIES = ("TransOnly", "Trans+RotOnly", "Obs_Seen")
SECTION = "## Node latency benchmark (issue 4)"


class Client:
    """Publishes goals and zones; waits for the result and the status of a goal."""

    def __init__(self, rt: RosRuntime) -> None:
        import rclpy

        self.node = rt.add(rclpy.create_node("bench_client", context=rt.context))
        self.cond = threading.Condition()
        self.status: dict[str, tuple[float, dict[str, str]]] = {}
        self.result: dict[str, float] = {}
        self.registered = False
        n = self.node
        self.pub_goal = n.create_publisher(PathMsg, plan_topic("scp", "goal"), RELIABLE)
        self.pub_zones = n.create_publisher(MarkerArray, ZONES_TOPIC, LATCHED)
        n.create_subscription(DiagnosticStatus, plan_topic("scp", "status"), self._on_status, RELIABLE)
        n.create_subscription(MultiDOFJointTrajectory, plan_topic("scp", "result"), self._on_result, RELIABLE,
                              raw=True)
        n.create_subscription(KeyValue, "mob/planner/register", self._on_register, LATCHED_SUB)

    def _on_status(self, msg: DiagnosticStatus) -> None:
        t = time.perf_counter()
        v = rc.status_values(msg)
        with self.cond:
            self.status[v["goal_id"]] = (t, v)
            self.cond.notify_all()

    def _on_result(self, data: bytes) -> None:
        _segment, stamp, _frame = rc.cdr_to_segment(data)  # decoded, as the choreographer does
        t = time.perf_counter()
        with self.cond:
            self.result[str(rc.goal_id_of(stamp))] = t
            self.cond.notify_all()

    def _on_register(self, msg: KeyValue) -> None:
        with self.cond:
            self.registered = self.registered or (msg.key == "scp" and bool(msg.value))
            self.cond.notify_all()

    def wait(self, predicate, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(what)
                self.cond.wait(min(left, 0.05))

    def ready(self) -> bool:
        return (self.registered and self.pub_goal.get_subscription_count() > 0
                and self.pub_zones.get_subscription_count() > 0)

    def run(self, request_poses, stamp_ns: int, expect_result: bool, timeout_s: float = 120.0):
        stamp = rc.ns_to_stamp(stamp_ns)
        gid = str(rc.goal_id_of(stamp))
        msg = rc.make_path(request_poses, stamp, "world")
        t0 = time.perf_counter()
        self.pub_goal.publish(msg)
        self.wait(lambda: gid in self.status and (gid in self.result or not expect_result), timeout_s, f"goal {gid}")
        t_status, values = self.status[gid]
        t_end = max(t_status, self.result.get(gid, t_status))
        return t_end - t0, values


def readme_section(out: dict) -> str:
    """The README section for one run (markdown)."""
    s, m = out["summary"], out["machine"]
    lines = [
        SECTION, "",
        ("End-to-end latency of the `planner_scp` node (goal `nav_msgs/Path` published -> result segment and "
        "status received and decoded, node in its own process, loopback-only Fast DDS) against the in-process "
        "`gusto.plan` of exactly the problem the node builds, alternating per repetition; "
        f"{s['problems']} seeded ISS problems ({', '.join(out['settings']['categories'])}), "
        f"N = {out['settings']['num_knots']}, {s['reps']} repetitions each (medians). "
        f"Machine: {m['cpus']} CPUs shared with other jobs, load average {m['load_average'][0]:.1f} at the end "
        "of the run, so single timings carry a few per cent of scheduling noise. Figures: "
        "`bench/node_latency.json`."), "",
        "Reproduce:", "", "```",
        "PYTHONPATH=. .venv/bin/python bench/bench_node.py --per-category 3 --reps 4 --readme bench/README.md",
        "```", "",
        ("| problem | in-process s | node latency s | overhead ms | overhead % | overhead, fastest reps % | "
         "node's solve s | latency - node's solve % | node-internal ms | transport ms |"),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in out["rows"]:
        lines.append(f"| {r['problem']} | {r['inprocess_solve_s']:.3f} | {r['node_latency_s']:.3f} | "
                     f"{1e3 * r['overhead_s']:+.1f} | {r['overhead_pct']:+.1f} | {r['overhead_min_pct']:+.1f} | "
                     f"{r['node_solve_s']:.3f} | "
                     f"{r['messaging_overhead_pct']:+.1f} | {1e3 * r['node_internal_s']:.1f} | "
                     f"{1e3 * r['transport_s']:.1f} |")
    verdict = "pass" if s["bar_median_overhead_below_5pct"] else "FAIL"
    lines += [
        "",
        (f"- median in-process plan {s['median_inprocess_solve_s']:.3f} s, median node latency "
        f"{s['median_node_latency_s']:.3f} s"),
        (f"- node overhead (latency - in-process plan, paired): median {s['median_overhead_ms']:+.1f} ms = "
        f"{s['median_overhead_pct']:+.1f} % (max {s['max_overhead_pct']:+.1f} %) -> bar median < 5 %: **{verdict}**"),
        (f"- the same from the fastest repetition of each side (noise only adds time): median "
         f"{s['median_overhead_min_pct']:+.1f} %, max {s['max_overhead_min_pct']:+.1f} %"),
        (f"- what the node adds to its own solve (latency - the solve time it reports): median "
        f"{s['median_messaging_overhead_pct']:.1f} % (max {s['max_messaging_overhead_pct']:.1f} %); node-internal "
        f"(goal receipt to status: checks, problem, segment, CDR, publication) median "
        f"{s['median_node_internal_ms']:.1f} ms, transport (DDS both ways, decoding, thread wake-ups) median "
        f"{s['median_transport_ms']:.1f} ms"),
        "",
        ("The paired difference swings by +-10 % from run to run because two solves of one problem differ that "
        "much on a shared machine; the last line isolates the node's own cost. Segments go on the wire as CDR "
        "packed with `struct` and are decoded the same way (`ros_convert.segment_to_cdr` / `cdr_to_segment`): "
        "building the 101-point MultiDOFJointTrajectory as rclpy message objects cost 8-12 ms per plan."),
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-category", type=int, default=3)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--num-knots", type=int, default=100)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("-o", "--output", default=str(ROOT / "bench" / "node_latency.json"))
    ap.add_argument("--readme", type=Path, help="write this benchmark's section into that README")
    ap.add_argument("--summarize-only", action="store_true", help="rewrite the README section from --output")
    args = ap.parse_args(argv)
    if args.summarize_only:
        if args.readme:
            replace_section(args.readme, SECTION, readme_section(json.loads(Path(args.output).read_text())))
        return 0

    settings = PlannerSettings.from_parameters({"num_knots": args.num_knots})
    config = settings.gusto_config()
    samples = [sample_problem("iss", c, args.seed, i, args.num_knots) for c in CATEGORIES
               for i in range(args.per_category)]

    with reserve_domain_id() as lease:
        env = loopback_environment(lease.domain_id)
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        node_proc = subprocess.Popen([sys.executable, "-m", "planner_scp.node", "--ros-args", "-p",
                                      f"num_knots:={args.num_knots}", "--log-level", "warn"],
                                     env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        rt = RosRuntime(domain_id=lease.domain_id, threads=2)
        rows = []
        try:
            client = Client(rt)
            client.wait(client.ready, 30.0, "planner node registration")
            stamp_ns = time.time_ns()

            def prepare(sample):
                p = sample.problem
                poses = [(p.start.position.tolist(), p.start.orientation.tolist()),
                         (p.goal.position.tolist(), p.goal.orientation.tolist())]
                zones = Zones(keep_in=(p.environment.keep_in,), obstacles=tuple(p.obstacles))
                client.pub_zones.publish(rc.zones_to_markers([p.environment.keep_in], [], rc.ns_to_stamp(time.time_ns()),
                                                             obstacles=list(p.obstacles)))
                time.sleep(0.3)  # zones and goal travel on different topics: let the zones land first
                req = rc.path_to_request(rc.make_path(poses, rc.ns_to_stamp(1), "world"))
                problem = build_problem(req, settings, zones)
                return poses, problem

            # warm-up: imports, first-call costs, DDS matching of the result path
            poses, problem = prepare(samples[0])
            plan(problem, config)
            stamp_ns += 1_000_000
            client.run(poses, stamp_ns, expect_result=True)

            for sample in samples:
                poses, problem = prepare(sample)
                inproc, node, solve_node, node_time = [], [], [], []
                status = ""
                for _ in range(args.reps):
                    t0 = time.perf_counter()
                    res = plan(problem, config)
                    inproc.append(time.perf_counter() - t0)
                    stamp_ns += 1_000_000
                    latency, values = client.run(poses, stamp_ns, expect_result=res.solved)
                    node.append(latency)
                    solve_node.append(float(values.get("solve_time_s", "nan")))
                    node_time.append(float(values.get("node_time_s", "nan")))
                    status = f"{res.status.value} / {values.get('response_name')}"
                med = statistics.median
                row = {
                    "problem": sample.problem.name, "category": sample.category, "num_knots": problem.num_knots,
                    "horizon_s": problem.horizon_s, "status_inprocess_node": status,
                    "scp_iterations": res.scp_iterations, "qp_iterations": res.qp_iterations,
                    "inprocess_solve_s": med(inproc), "node_latency_s": med(node),
                    "node_solve_s": med(solve_node), "node_time_s": med(node_time),
                }
                row["inprocess_min_s"], row["node_latency_min_s"] = min(inproc), min(node)
                # scheduling noise only ever adds time: the fastest of the repetitions is the robust estimate
                row["overhead_min_pct"] = 100.0 * (min(node) - min(inproc)) / min(inproc)
                row["overhead_s"] = row["node_latency_s"] - row["inprocess_solve_s"]
                row["overhead_pct"] = 100.0 * row["overhead_s"] / row["inprocess_solve_s"]
                row["node_internal_s"] = row["node_time_s"] - row["node_solve_s"]
                row["transport_s"] = row["node_latency_s"] - row["node_time_s"]
                row["messaging_overhead_pct"] = 100.0 * (row["node_latency_s"] - row["node_solve_s"]) / row["node_solve_s"]
                rows.append(row)
                print(f"{row['problem']:<28} {status:<22} in-process {row['inprocess_solve_s']:.3f} s  node "
                      f"{row['node_latency_s']:.3f} s  overhead {1e3 * row['overhead_s']:+.1f} ms "
                      f"({row['overhead_pct']:+.1f} %), node-internal {1e3 * row['node_internal_s']:.1f} ms, "
                      f"transport {1e3 * row['transport_s']:.1f} ms", flush=True)
        finally:
            rt.close()
            node_proc.terminate()
            try:
                node_proc.wait(10)
            except subprocess.TimeoutExpired:
                node_proc.kill()

    med = statistics.median
    summary = {
        "problems": len(rows), "reps": args.reps,
        "median_inprocess_solve_s": med(r["inprocess_solve_s"] for r in rows),
        "median_node_latency_s": med(r["node_latency_s"] for r in rows),
        "median_overhead_ms": 1e3 * med(r["overhead_s"] for r in rows),
        "median_overhead_pct": med(r["overhead_pct"] for r in rows),
        "max_overhead_pct": max(r["overhead_pct"] for r in rows),
        "median_overhead_min_pct": med(r["overhead_min_pct"] for r in rows),
        "max_overhead_min_pct": max(r["overhead_min_pct"] for r in rows),
        "median_messaging_overhead_pct": med(r["messaging_overhead_pct"] for r in rows),
        "max_messaging_overhead_pct": max(r["messaging_overhead_pct"] for r in rows),
        "median_node_internal_ms": 1e3 * med(r["node_internal_s"] for r in rows),
        "median_transport_ms": 1e3 * med(r["transport_s"] for r in rows),
    }
    summary["bar_median_overhead_below_5pct"] = summary["median_overhead_pct"] < 5.0
    out = {
        "benchmark": "planner_scp node end-to-end latency vs in-process solve",
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count(), "load_average": os.getloadavg()},
        "settings": {"environment": "iss", "categories": CATEGORIES, "seed": args.seed,
                     "num_knots": args.num_knots, "dds": "Fast DDS, loopback-only profile, node in its own process"},
        "summary": summary, "rows": rows,
    }
    Path(args.output).write_text(json.dumps(out, indent=1))
    print(json.dumps(summary, indent=1))
    if args.readme:
        replace_section(args.readme, SECTION, readme_section(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
