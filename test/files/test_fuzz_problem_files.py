"""Property-based fuzzing of the problem-file entry point: any mapping either loads into a valid
problem or raises ProblemError naming a field; never another exception."""

import json
import math

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from planner_scp.core.errors import ProblemError
from planner_scp.core.problem import PlanProblem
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
    lo, hi = (np.array([10.3, -9.0, 4.2]), np.array([11.6, -3.2, 5.5])) if env == "iss" else \
        (np.array([-0.7, -0.7, -0.675]), np.array([0.7, 0.7, -0.675]))
    q = rng.normal(size=4) if env == "iss" else np.array([0, 0, rng.normal(), rng.normal()])
    return {"position": rng.uniform(lo, hi).tolist(), "orientation": (q / np.linalg.norm(q)).tolist()}


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem_dicts)
def test_arbitrary_problem_dicts_load_or_name_a_field(data):
    try:
        pb = problem_from_dict(data)
    except ProblemError as exc:
        assert exc.field and str(exc).startswith(exc.field)
        return
    assert isinstance(pb, PlanProblem)
    assert math.isfinite(pb.horizon_s) and pb.horizon_s > 0
    assert np.isclose(np.linalg.norm(pb.start.orientation), 1.0)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["iss", "granite"]), st.booleans())
def test_plausible_problems_validate_consistently(seed, env, with_obstacle):
    """Random near-valid problems: accepted ones satisfy every documented invariant."""
    rng = np.random.default_rng(seed)
    data = {"environment": env, "start": _plausible_pose(rng, env), "goal": _plausible_pose(rng, env), "num_knots": 20}
    if with_obstacle:
        c = np.asarray(data["start"]["position"]) + rng.normal(scale=0.5, size=3)
        size = rng.uniform(0.05, 0.6, size=3)
        data["obstacles"] = [{"min": (c - size / 2).tolist(), "max": (c + size / 2).tolist()}]
    try:
        pb = problem_from_dict(data)
    except ProblemError as exc:
        assert exc.field.split(".")[0] in {"start", "goal", "obstacles[0]"}, exc
        return
    keep = pb.environment.keep_in
    for s in (pb.start, pb.goal):
        assert keep.contains(s.position, margin=pb.robot_radius)
        for box in pb.obstacles:
            assert box.signed_distance(s.position)[0] >= pb.safe_distance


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
