"""A fuzzing client on the planner node's real services and topics (rclpy, loopback DDS):

* SetParameters / SetParametersAtomically requests with wrong types (every ROS parameter type),
  out-of-range values (beyond each documented bound, NaN, inf), unknown names and mixed requests:
  each is accepted exactly when the documented rule below says so (a table written from
  docs/ros_interface.md, not read from the implementation), a refusal carries its reason, the
  parameter keeps its value, the node stays alive and plans correctly afterwards;
* goal bursts of 200 and 1,000 goals published back to back: every goal the node sees (its goal
  callback, counted in-process) gets exactly one status (PREEMPTED counts as one), none of the goals
  it never saw gets one, the newest goal is seen and planned; what DDS dropped on the way (goals
  never delivered to the node, statuses never delivered to the client) is counted and printed.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import GOAL, START, hard_timeout, make_collector, wait_for
from test_planner_node import Harness, _check_segment
from trajectory_msgs.msg import MultiDOFJointTrajectory

from planner_scp.ros import convert as rc
from planner_scp.ros.env import reserve_domain_id
from planner_scp.ros.interface import PlanResponse, plan_topic
from planner_scp.ros.node import PlannerNode
from planner_scp.ros.params import PARAMETERS
from planner_scp.ros.runtime import RosRuntime

pytestmark = pytest.mark.ros

# ----------------------------------------------------------------------------- the documented rule
#: ROS type of each parameter and the values it accepts, as docs/ros_interface.md and
#: config/planner_scp.yaml state them: ("int"|"double", lo, hi, lo_open, extra allowed values),
#: ("bool",), ("string", allowed values or None for "checked otherwise").
DOCUMENTED: dict[str, tuple] = {
    "environment": ("string", ("iss", "granite")),
    "max_iterations": ("int", 1, 1000, False, ()),
    "osqp_max_iter": ("int", 1, 1_000_000, False, ()),
    "osqp_eps_abs": ("double", 0.0, 1.0, True, ()),
    "osqp_eps_rel": ("double", 0.0, 1.0, False, ()),
    "osqp_fallback": ("string", ("", "clarabel")),
    "convergence_tolerance": ("double", 0.0, 10.0, True, ()),
    "dual_warm_start": ("bool",), "dual_restart": ("bool",), "equality_start": ("bool",),
    "newton_restart": ("bool",), "lazy_trust_region": ("bool",), "coarse_start": ("bool",),
    "equality_start_max_knots": ("int", 0, 1_000_000, False, ()),
    "num_knots": ("int", 4, 2000, False, (0,)),
    "time_step_s": ("double", 0.0, 10.0, True, ()),
    "horizon_rule": ("string", ("auto", "fixed")),
    "horizon_s": ("double", 0.0, 3600.0, True, ()),
    "horizon_margin": ("double", 1.0, 10.0, False, ()),
    "initial_guess": ("string", ("auto", "cold", "nn", "nn_set")),
    "model_path": ("string", ("",)),  # or an existing model prefix; the fuzz draws none
    "zones_file": ("string", ("",)),  # or an existing zone file; the fuzz draws none
    "zone_inflation": ("double", 0.0, 1.0, False, ()),
    "goal_tolerance_pos": ("double", 0.0, 1.0, True, ()),
    "goal_tolerance_att": ("double", 0.0, 3.1416, True, ()),
    "robot_radius": ("double", 0.0, 1.0, False, ()),
    "clearance": ("double", 0.0, 1.0, False, ()),
    "faceforward": ("bool",),
    "desired_vel": ("double", 0.0, 1.0, True, ()),
    "desired_accel": ("double", 0.0, 1.0, True, ()),
    "desired_omega": ("double", 0.0, 3.1416, True, ()),
    "desired_alpha": ("double", 0.0, 3.1416, True, ()),
    "desired_rate": ("double", 1.0, 62.5, False, ()),
    "max_time": ("double", 0.0, 3600.0, False, ()),
}
TYPES = {"bool": ParameterType.PARAMETER_BOOL, "int": ParameterType.PARAMETER_INTEGER,
         "double": ParameterType.PARAMETER_DOUBLE, "string": ParameterType.PARAMETER_STRING,
         "byte_array": ParameterType.PARAMETER_BYTE_ARRAY, "bool_array": ParameterType.PARAMETER_BOOL_ARRAY,
         "int_array": ParameterType.PARAMETER_INTEGER_ARRAY, "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
         "string_array": ParameterType.PARAMETER_STRING_ARRAY, "not_set": ParameterType.PARAMETER_NOT_SET}
#: the values every test plan starts from (small N: fast plans)
SANE = {"num_knots": 20, "max_iterations": 20, "initial_guess": "cold", "environment": "iss", "max_time": 10.0}


def documented_ok(name: str, kind: str, value: Any) -> bool:
    """Whether the documentation says the node accepts ``value`` of ROS type ``kind`` for ``name``."""
    rule = DOCUMENTED.get(name)
    if rule is None or kind != rule[0]:
        return False  # undeclared, or a type other than the declared one (no dynamic typing)
    if kind == "bool":
        return True
    if kind == "string":
        return value in rule[1]
    _, lo, hi, lo_open, extra = rule
    if value in extra:
        return True
    if not math.isfinite(value):
        return False
    return (value > lo if lo_open else value >= lo) and value <= hi


def raw_value(kind: str, value: Any) -> ParameterValue:
    pv = ParameterValue(type=TYPES[kind])
    if kind == "not_set":  # on a declared parameter: an attempt to undeclare it
        return pv
    setattr(pv, {"bool": "bool_value", "int": "integer_value", "double": "double_value", "string": "string_value",
                 "byte_array": "byte_array_value", "bool_array": "bool_array_value",
                 "int_array": "integer_array_value", "double_array": "double_array_value",
                 "string_array": "string_array_value"}[kind], value)
    return pv


def draw(rng: np.random.Generator) -> tuple[str, str, Any]:
    """One fuzzed (name, ROS type, value): mostly declared names, every type, values in and out of range."""
    names = list(DOCUMENTED)
    name = names[int(rng.integers(len(names)))] if rng.random() < 0.9 else \
        str(rng.choice(["nonsense", "num_knot", "NUM_KNOTS", "planner_scp.num_knots", "use_sim_time_", "x" * 200]))
    rule = DOCUMENTED.get(name, ("double", 0.0, 1.0, False, ()))
    kind = rule[0] if rng.random() < 0.6 else str(rng.choice(list(TYPES)))
    if kind == "bool":
        return name, kind, bool(rng.random() < 0.5)
    if kind == "int":
        lo, hi = (rule[1], rule[2]) if rule[0] == "int" else (0, 10)
        value = int(rng.choice([lo - 1, lo, hi, hi + 1, 0, -1, 2**62, -(2**62), int(rng.integers(lo, hi + 1))]))
        return name, kind, value
    if kind == "double":
        lo, hi = (rule[1], rule[2]) if rule[0] == "double" else (0.0, 1.0)
        value = float(rng.choice([lo, hi, lo - 1e-9, hi * (1 + 1e-9) + 1e-12, 0.0, -0.0, -1.0, float("nan"),
                                  float("inf"), -float("inf"), 1e308, float(rng.uniform(lo, hi))]))
        return name, kind, value
    if kind == "string":
        options = list(rule[1]) if rule[0] == "string" else ["iss"]
        return name, kind, str(rng.choice(options + ["", "mars", "AUTO", "cold ", "\u00e9", "x" * 300]))
    if kind == "byte_array":
        return name, kind, [bytes([int(b)]) for b in rng.integers(0, 256, size=int(rng.integers(0, 4)))]
    if kind == "bool_array":
        return name, kind, [bool(b) for b in rng.integers(0, 2, size=int(rng.integers(0, 4)))]
    if kind == "int_array":
        return name, kind, [int(v) for v in rng.integers(-5, 5, size=int(rng.integers(0, 4)))]
    if kind == "double_array":
        return name, kind, [float(v) for v in rng.normal(size=int(rng.integers(0, 4)))]
    if kind == "not_set":
        return name, kind, None
    return name, kind, [str(v) for v in rng.choice(["a", "iss", ""], size=int(rng.integers(0, 4)))]


class ParamClient:
    """The node's SetParameters and SetParametersAtomically services, called as any remote client would."""

    def __init__(self, h: Harness) -> None:
        self.h = h
        self.atomic = h.client.create_client(SetParametersAtomically, "planner_scp/set_parameters_atomically")
        wait_for(self.atomic.service_is_ready, 10.0, "set_parameters_atomically")

    def _call(self, client: Any, request: Any) -> Any:
        fut = client.call_async(request)
        wait_for(fut.done, 10.0, "a parameter service response")
        return fut.result()

    def set(self, items: list[tuple[str, str, Any]]) -> list[Any]:
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name=n, value=raw_value(k, v)) for n, k, v in items]
        return list(self._call(self.h.params, req).results)

    def set_atomically(self, items: list[tuple[str, str, Any]]) -> Any:
        req = SetParametersAtomically.Request()
        req.parameters = [ParameterMsg(name=n, value=raw_value(k, v)) for n, k, v in items]
        return self._call(self.atomic, req).result


def _value(node: PlannerNode, name: str) -> Any:
    return node.get_parameter(name).value if node.has_parameter(name) else "<undeclared>"


def _same(a: Any, b: Any) -> bool:
    return (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)) or a == b


def fuzz_parameters(h: Harness, cases: int, seed: int) -> Counter:
    """``cases`` fuzzed SetParameters requests (1-3 parameters each) and a few atomic ones, each checked
    against the documented rule; returns the outcome counts."""
    rng = np.random.default_rng(seed)
    client = ParamClient(h)
    outcomes: Counter = Counter()
    # found by this fuzz: a name too long for a file made the environment check raise OSError inside the
    # parameter callback, and the service never answered
    fixed = [[("environment", "string", "x" * 300)], [("model_path", "string", "y" * 5000)],
             [("zones_file", "string", "z" * 300)]]
    for k in range(cases):
        items = fixed[k] if k < len(fixed) else [draw(rng) for _ in range(int(rng.integers(1, 4)))]
        before = {n: _value(h.node, n) for n, _, _ in items}
        results = client.set(items)
        assert len(results) == len(items)
        for (name, kind, value), res in zip(items, results, strict=True):
            expected = documented_ok(name, kind, value)
            assert res.successful == expected, (name, kind, value, res.reason)
            if not res.successful:
                assert res.reason, (name, kind, value)
                if name in DOCUMENTED and kind == DOCUMENTED[name][0]:
                    assert name in res.reason, (name, value, res.reason)  # our validator names the parameter
            outcomes["accepted" if res.successful else "rejected_with_reason"] += 1
        for name, kind, value in items:  # the last write of a name wins; a refused one changes nothing
            accepted = [v for (n, k, v), r in zip(items, results, strict=True) if n == name and r.successful]
            now = _value(h.node, name)
            assert _same(now, accepted[-1]) if accepted else _same(now, before[name]), (name, now, items)
    # atomically: one bad parameter refuses the whole request and changes nothing
    for _ in range(max(1, cases // 10)):
        bad = ("num_knots", "int", 1)
        good = ("max_iterations", "int", int(rng.integers(1, 1001)))
        before = _value(h.node, "max_iterations")
        res = client.set_atomically([good, bad])
        assert not res.successful and res.reason, res
        assert _value(h.node, "max_iterations") == before
        assert client.set_atomically([good]).successful
        outcomes["atomic_refused_whole"] += 1
    # back to the defaults and small plans, through the service as well
    values = {**{n: spec.default for n, spec in PARAMETERS.items()}, **SANE}
    res = client.set([(n, PARAMETERS[n].kind, v) for n, v in values.items()])
    assert all(r.successful for r in res), [r.reason for r in res]
    return outcomes


def test_parameter_service_fuzz_rejects_with_reasons_and_the_node_plans_afterwards():
    with hard_timeout(120), reserve_domain_id() as lease, RosRuntime(domain_id=lease.domain_id) as rt:
        h = Harness(rt, **SANE)
        # the documented table covers every declared parameter of the node, and nothing else
        assert set(DOCUMENTED) == set(PARAMETERS)
        outcomes = fuzz_parameters(h, cases=300, seed=23)
        print(f"\nSetParameters fuzz: {dict(outcomes)}")
        assert outcomes["accepted"] > 30 and outcomes["rejected_with_reason"] > 300  # both sides exercised
        st, seg = h.answer(h.send([START, GOAL]), timeout_s=30)
        assert st["response"] == "1" and st["num_knots"] == "20", st
        _check_segment(seg, START, GOAL, 20)


# ----------------------------------------------------------------------------- goal bursts
class CountingPlannerNode(PlannerNode):
    """The planner node, counting in-process what its goal callback saw and every status it published."""

    def __init__(self, **kw: Any) -> None:
        self.seen: list[str] = []
        self.published: list[tuple[str, int]] = []
        self._count_lock = threading.Lock()
        super().__init__(**kw)

    def _on_goal(self, msg: Any) -> None:
        with self._count_lock:
            self.seen.append(str(rc.goal_id_of(msg.header.stamp)))
        super()._on_goal(msg)

    def _publish_status(self, job: Any, code: PlanResponse, message: str) -> None:
        with self._count_lock:
            self.published.append((str(job.request.goal_id), int(code)))
        super()._publish_status(job, code, message)


#: the client's status subscription keeps up to 2,000 (the node's writer still keeps its last 100)
DEEP = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                  history=HistoryPolicy.KEEP_LAST)


def goal_burst(n: int, domain_id: int) -> dict[str, Any]:
    """Publish ``n`` goals back to back to a counting planner node; check the accounting; the figures."""
    from nav_msgs.msg import Path
    from rclpy.node import Node

    from choreographer_sim.ros.system import to_parameters
    from planner_scp.ros.qos import RELIABLE

    kinds = {k: s.kind for k, s in PARAMETERS.items()}
    with RosRuntime(domain_id=domain_id) as rt:
        node = rt.add(CountingPlannerNode(context=rt.context, parameter_overrides=to_parameters(
            {"num_knots": 20, "initial_guess": "cold"}, kinds)))
        col = rt.add(make_collector(rt.context, {plan_topic("scp", "status"): (DiagnosticStatus, DEEP)}))
        results = rt.add(make_collector(rt.context, {plan_topic("scp", "result"): (MultiDOFJointTrajectory, RELIABLE)},
                                        "result_collector"))
        client = rt.add(Node("burst_client", context=rt.context))
        pub = client.create_publisher(Path, plan_topic("scp", "goal"), RELIABLE)
        wait_for(lambda: col.matched() and results.matched() and pub.get_subscription_count() > 0, 10.0,
                 "the burst client and the planner")
        base = time.time_ns()
        sent = [str(rc.goal_id_of(rc.ns_to_stamp(base + 1000 * i))) for i in range(n)]
        t0 = time.monotonic()
        for i in range(n):
            pub.publish(rc.make_path([START, GOAL], rc.ns_to_stamp(base + 1000 * i), "world"))
        publish_s = time.monotonic() - t0
        last = sent[-1]
        # the newest goal is kept by every history on the way: it is seen, and planned
        wait_for(lambda: any(g == last and c == 1 for g, c in node.published), 60.0, "the newest goal's SUCCESS")
        wait_for(lambda: not node.busy, 30.0, "the node to be idle")
        wait_for(lambda: any(str(rc.goal_id_of(m.header.stamp)) == last
                             for m in results.get(plan_topic("scp", "result"))), 10.0, "the newest goal's segment")
        # the node's answers are ordered on plan/status: once the newest goal's status is here, every
        # status the client will ever get is here
        wait_for(lambda: any(rc.status_values(m).get("goal_id") == last for m in col.get(plan_topic("scp", "status"))),
                 10.0, "the newest goal's status at the client")
        with node._count_lock:
            seen, published = list(node.seen), list(node.published)
        received = [rc.status_values(m) for m in col.get(plan_topic("scp", "status"))]
        wall_s = time.monotonic() - t0
        # the same node plans correctly afterwards
        after = str(rc.goal_id_of(rc.ns_to_stamp(base + 1000 * n + 10**6)))
        pub.publish(rc.make_path([START, GOAL], rc.ns_to_stamp(base + 1000 * n + 10**6), "world"))
        segs = wait_for(lambda: [m for m in results.get(plan_topic("scp", "result"))
                                 if str(rc.goal_id_of(m.header.stamp)) == after], 30.0, "the next goal's segment")
        assert (after, 1) in node.published
        _check_segment(segs[0], START, GOAL, 20)

    per_goal = Counter(g for g, _ in published)
    assert set(seen) <= set(sent) and len(seen) == len(set(seen))
    assert last in seen
    assert set(per_goal) == set(seen), set(seen) ^ set(per_goal)  # statuses for exactly the goals it saw
    assert all(c == 1 for c in per_goal.values()), [g for g, c in per_goal.items() if c != 1]
    codes = Counter(PlanResponse(c).name for _, c in published)
    assert set(codes) <= {"PREEMPTED", "SUCCESS"}, codes
    got = Counter(v["goal_id"] for v in received)
    assert all(c == 1 for c in got.values()) and set(got) <= set(seen)  # no duplicate, none invented
    return {"goals_sent": n, "goals_seen_by_node": len(seen), "goals_dropped_by_dds": n - len(seen),
            "statuses_published": len(published), "statuses_received_by_client": len(got),
            "statuses_dropped_by_dds": len(published) - len(got), "codes": dict(codes),
            "publish_s": round(publish_s, 3), "wall_s": round(wall_s, 2)}


@pytest.mark.parametrize("n", [200, 1000])
def test_a_goal_burst_gets_one_status_per_goal_the_node_sees(n):
    with hard_timeout(120), reserve_domain_id() as lease:
        figures = goal_burst(n, lease.domain_id)
        print(f"\ngoal burst of {n}: {figures}")
        assert figures["codes"].get("SUCCESS", 0) >= 1
