"""Property-based fuzzing of the problem-file entry point: any mapping either loads into a valid
problem or raises ProblemError naming a field; never another exception."""

import json
import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from planner_scp.core.errors import ProblemError
from planner_scp.files.problem_file import load_problem, problem_from_dict

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.integers(-10**6, 10**6),
                   st.sampled_from([0.0, -0.0, 1.0, 1e308, -1e-300]))
junk = st.one_of(st.none(), st.booleans(), st.text(max_size=5), floats, st.lists(floats, max_size=5),
                 st.dictionaries(st.text(max_size=4), floats, max_size=3))
vec3 = st.one_of(st.lists(floats, min_size=3, max_size=3), junk)
vec4 = st.one_of(st.lists(floats, min_size=4, max_size=4), junk)
pose = st.one_of(st.fixed_dictionaries({"position": vec3, "orientation": vec4}), junk,
                 st.fixed_dictionaries({"position": vec3, "orientation": vec4, "velocity": vec3, "extra": junk}))
problem_dicts = st.fixed_dictionaries(
    {"start": pose, "goal": pose},
    optional={"environment": st.one_of(st.sampled_from(["iss", "granite", "moon"]), junk),
              "obstacles": st.one_of(st.lists(st.fixed_dictionaries({"min": vec3, "max": vec3}), max_size=3), junk),
              "num_knots": st.one_of(st.integers(-5, 3000), junk), "horizon_s": st.one_of(floats, junk),
              "time_step_s": st.one_of(floats, junk), "limits": st.one_of(st.dictionaries(
                  st.sampled_from(["v_max", "w_max", "f_max", "m_max", "jerk"]), floats, max_size=3), junk),
              "goal_tolerance": st.one_of(st.fixed_dictionaries({"position": floats, "attitude": floats}), junk),
              "robot": st.one_of(st.fixed_dictionaries({}, optional={"radius": floats, "clearance": floats,
                                                                       "mass": floats}), junk),
              "solver": st.one_of(st.dictionaries(st.sampled_from(["max_iterations", "rho_1", "osqp_polish", "x"]),
                                                  junk, max_size=2), junk)})


def _plausible_pose(rng, env):
    """A pose in the environment's keep-in box shrunk by 0.3 m (4 times in 5) or anywhere in it grown by
    0.3 m (some outside it, some inside but too near its walls for the robot); a unit quaternion (yaw
    only on the planar table)."""
    from planner_scp.files.environment import load_environment

    e = load_environment(env)
    grow = -0.3 if rng.random() < 0.8 else 0.3
    lo, hi = e.keep_in.lo - grow, e.keep_in.hi + grow
    p = rng.uniform(lo, hi)
    if e.planar:
        p[2] = e.plane_z
    q = rng.normal(size=4) if not e.planar else np.array([0, 0, rng.normal(), rng.normal()])
    return {"position": p.tolist(), "orientation": (q / np.linalg.norm(q)).tolist()}


def _violations(data) -> set[str]:
    """The fields a near-valid problem violates, computed here from the documented rules (README, formats.md):
    start and goal inside the keep-in box shrunk by the robot radius (0.26 m), and at least radius +
    clearance (0.05 m) from every keep-out box (clamp distance, negative inside)."""
    from planner_scp.files.environment import load_environment

    keep = load_environment(data["environment"]).keep_in
    radius, clearance = 0.26, 0.05
    bad = set()
    for label in ("start", "goal"):
        p = np.asarray(data[label]["position"])
        if np.any(p < keep.lo + radius) or np.any(p > keep.hi - radius):
            bad.add(f"{label}.position")
        for box in data.get("obstacles", []):
            lo, hi = np.asarray(box["min"]), np.asarray(box["max"])
            d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
            dist = np.linalg.norm(d) if np.any(d > 0) else -np.min(np.minimum(p - lo, hi - p))
            if dist < radius + clearance:
                bad.add(f"{label}.position")
    return bad


def test_plausible_problems_validate_consistently():
    """600 seeded near-valid problems: each is accepted exactly when the independent rules above say so;
    a rejection names a field the rules say is violated; an accepted one satisfies every documented
    invariant. Both outcomes must be common, or the sweep would prove nothing."""
    counts = {"accepted": 0, "rejected": 0}
    for seed in range(600):
        rng = np.random.default_rng([seed, 9])
        env = ("iss", "granite")[seed % 2]
        data = {"environment": env, "start": _plausible_pose(rng, env), "goal": _plausible_pose(rng, env),
                "num_knots": 20}
        if rng.random() < 0.5:
            c = np.asarray(data["start"]["position"]) + rng.normal(scale=0.5, size=3)
            size = rng.uniform(0.05, 0.6, size=3)
            data["obstacles"] = [{"min": (c - size / 2).tolist(), "max": (c + size / 2).tolist()}]
        expected = _violations(data)
        try:
            pb = problem_from_dict(data)
        except ProblemError as exc:
            counts["rejected"] += 1
            assert expected, (seed, "rejected though valid", exc)
            assert exc.field in expected, (seed, exc.field, expected, exc)
            continue
        counts["accepted"] += 1
        assert not expected, (seed, "accepted though invalid", expected)
        keep = pb.environment.keep_in
        for state in (pb.start, pb.goal):
            assert keep.contains(state.position, margin=pb.robot_radius)
            for box in pb.obstacles:
                assert box.signed_distance(state.position)[0] >= pb.safe_distance
        assert math.isfinite(pb.horizon_s) and pb.horizon_s > 0 and pb.num_knots == 20
    print(f"\nnear-valid problem sweep: {counts}")
    assert counts["accepted"] >= 100 and counts["rejected"] >= 100, counts


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=200))
@example(b"?")  # YAML {None: None}: found by this test on a fresh clone
def test_arbitrary_file_bytes(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp("fz") / "p.yaml"
    path.write_bytes(blob)
    try:
        load_problem(path)
    except ProblemError as exc:
        assert exc.field


def test_json_and_yaml_give_the_same_problem(tmp_path):
    data = {"environment": "iss", "start": {"position": [10.9, -8.0, 4.8], "orientation": [0, 0, 0, 1]},
            "goal": {"position": [11.2, -6.8, 5.0], "orientation": [0, 0, 0, 1]}, "num_knots": 25}
    (tmp_path / "p.json").write_text(json.dumps(data))
    import yaml

    (tmp_path / "p.yaml").write_text(yaml.safe_dump(data))
    a, b = load_problem(tmp_path / "p.json"), load_problem(tmp_path / "p.yaml")
    assert a.horizon_s == b.horizon_s and a.num_knots == b.num_knots == 25


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_plan_never_raises_on_valid_problems(seed):
    """Whatever the sampled problem, plan() returns a result with a known status and finite numbers."""
    from planner_scp.core.result import PlanStatus
    from planner_scp.learning.offline.sampler import CATEGORIES, sample_problem
    from planner_scp.scp.config import GustoConfig
    from planner_scp.scp.gusto import plan

    rng = np.random.default_rng(seed)
    env = ["iss", "granite"][int(rng.integers(2))]
    sample = sample_problem(env, CATEGORIES[int(rng.integers(4))], seed, 0, num_knots=int(rng.integers(8, 20)))
    res = plan(sample.problem, GustoConfig(max_iterations=int(rng.integers(1, 6))))
    assert res.status in set(PlanStatus)
    assert res.trajectory is not None and res.trajectory.is_finite()
    assert res.qp_iterations >= res.scp_iterations >= 1


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["max_iterations", "rho_0", "rho_1", "beta_fail", "penalty_init", "osqp_eps_abs",
                                        "osqp_polish", "time_limit_s", "nonsense"]), junk, max_size=3))
def test_solver_overrides_validate(overrides):
    from planner_scp.scp.config import GustoConfig

    try:
        cfg = GustoConfig().with_overrides(overrides, field_prefix="solver")
    except ProblemError as exc:
        assert exc.field.startswith("solver.")
        return
    assert 0 < cfg.rho_0 < cfg.rho_1 < 1 and cfg.max_iterations >= 1
