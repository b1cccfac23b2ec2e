"""Obstacle-set warm-start model (issue 6): invariance, any obstacle count, files, training, shipped model, selection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from planner_scp.core.problem import Box, PlanProblem, State
from planner_scp.files.environment import load_environment
from planner_scp.files.resources import models_dir
from planner_scp.learning.offline.sampler import sample_problem
from planner_scp.learning.offline.train import TrainConfig, fit_model, split_indices
from planner_scp.learning.runtime import polyfit
from planner_scp.learning.runtime.loader import load_model
from planner_scp.learning.runtime.model import WarmStartModel
from planner_scp.learning.runtime.set_model import (
    NUM_POSE,
    ObstacleSetNet,
    SetNetConfig,
    SetWarmStartModel,
    encode_set,
    fit_normalisation,
    pack,
)
from planner_scp.learning.runtime.targets import REST_TO_REST, prior_coefficients

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = models_dir() / "obstacle_set"


def _padded(problems: list[PlanProblem]) -> np.ndarray:
    """Packed rows of several problems, NaN-padded to the largest obstacle count."""
    rows = [encode_set(p)[0] for p in problems]
    width = max(len(r) for r in rows)
    return np.stack([np.concatenate([r, np.full(width - len(r), np.nan)]) for r in rows])


def _synthetic(n: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """Packed inputs of sampled problems (0-3 boxes) and targets that depend on the boxes (no solves)."""
    cats = ("Trans+RotOnly", "Obs_Seen", "Obs_Multi")
    problems = [sample_problem("iss", cats[i % 3], 5, i, 10).problem for i in range(n)]
    x = _padded(problems)
    boxes = np.nan_to_num(x[:, NUM_POSE:].reshape(n, -1, 6)[..., 0:3] - x[:, None, 0:3])
    bump = np.tanh(boxes.sum(axis=1))  # (n, 3): order-free function of the boxes
    y = prior_coefficients(x[:, :NUM_POSE], REST_TO_REST)
    y[:, 0:12] += 0.05 * np.repeat(bump, 4, axis=1)
    return x, y


@pytest.fixture(scope="module")
def small_model() -> SetWarmStartModel:
    torch.manual_seed(0)
    x, y = _synthetic(60)
    norm, tok = fit_normalisation(x, y - prior_coefficients(x[:, :NUM_POSE], REST_TO_REST))
    return SetWarmStartModel(ObstacleSetNet(SetNetConfig(width=32, heads=2, layers=1, head_hidden=(64,))), norm, tok)


def _problem(n_obs: int) -> PlanProblem:
    env = load_environment("iss")
    a, b = np.array([10.9, -8.0, 4.8]), np.array([10.9, -4.0, 4.9])
    boxes = [Box(c - 0.15, c + 0.15) for c in (np.array([10.9, -6.0, 4.85]), np.array([11.2, -5.0, 4.6]),
                                               np.array([10.6, -7.0, 5.1]))[:n_obs]]
    return PlanProblem.create(env, State(a, np.array([0, 0, 0, 1.0])), State(b, np.array([0, 0, 0.258819, 0.965926])),
                              boxes, num_knots=40, name=f"set-test-{n_obs}")


def test_prediction_is_invariant_to_obstacle_order(small_model):
    p = _problem(3)
    x, _ = encode_set(p)
    boxes = x[NUM_POSE:].reshape(3, 6)
    base = small_model.predict(x)
    for perm in ([2, 0, 1], [1, 2, 0], [2, 1, 0]):
        assert np.allclose(small_model.predict(pack(x[:NUM_POSE], boxes[perm])), base, atol=1e-5)
    # padding with absent (NaN) boxes, anywhere, changes nothing either
    padded = pack(x[:NUM_POSE], np.concatenate([boxes[:1], np.full((2, 6), np.nan), boxes[1:]]))
    assert np.allclose(small_model.predict(padded), base, atol=1e-5)


@pytest.mark.parametrize("n_obs", [0, 1, 3])
def test_any_number_of_obstacles_gives_finite_coefficients(small_model, n_obs):
    x, sign = encode_set(_problem(n_obs))
    assert x.shape == (NUM_POSE + 6 * n_obs,) and sign in (1.0, -1.0)
    c = small_model.predict(x)
    assert c.shape == (polyfit.NUM_COEFFICIENTS,) and np.all(np.isfinite(c))
    if n_obs:
        assert not np.allclose(c, small_model.predict(x[:NUM_POSE]))  # the boxes are seen


def test_save_load_round_trip_and_dispatch(small_model, tmp_path):
    x = _padded([_problem(k) for k in (0, 1, 3)])
    small_model.save(tmp_path / "m", extra={"dataset": {"manifest_sha256": "abc"}})
    meta = yaml.safe_load((tmp_path / "m.json").read_text())
    assert meta["architecture"]["class"] == "ObstacleSetNet" and meta["dataset"]["manifest_sha256"] == "abc"
    assert "token_normalisation" in meta and "normalisation" in meta
    loaded = load_model(tmp_path / "m.pt")
    assert isinstance(loaded, SetWarmStartModel)
    assert np.allclose(loaded.predict(x), small_model.predict(x), atol=1e-6)
    with pytest.raises(ValueError, match="not the MLP"):
        WarmStartModel.load(tmp_path / "m")
    raw = bytearray((tmp_path / "m.pt").read_bytes())
    raw[-10] ^= 0xFF
    (tmp_path / "m.pt").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="hash"):
        load_model(tmp_path / "m")
    # the MLP still loads through the same entry point, as before
    assert isinstance(load_model(models_dir() / "default"), WarmStartModel)


def test_short_training_run_reduces_validation_loss():
    x, y = _synthetic(120)
    split = split_indices(len(x), 0, 0.2, 0.0)
    cfg = TrainConfig(architecture="set", epochs=8, batch_size=32, patience=8, threads=1, set_width=32,
                      set_heads=2, set_layers=1)
    model, history = fit_model(x, y, split, cfg)
    assert isinstance(model, SetWarmStartModel)
    assert min(h["val_mse"] for h in history[1:]) < 0.7 * history[0]["val_mse"]


@pytest.mark.skipif(not SHIPPED.with_suffix(".pt").exists(), reason="no shipped obstacle-set model")
def test_shipped_set_model_warm_start_converges_on_two_obstacles():
    from planner_scp.scp.gusto import plan

    meta = yaml.safe_load(SHIPPED.with_suffix(".json").read_text())
    assert meta["architecture"]["class"] == "ObstacleSetNet" and meta["dataset"]["manifest_sha256"]
    assert SHIPPED.with_suffix(".pt").stat().st_size < 5e6
    problem = _problem(2)
    result = plan(problem, initial_guess="nn_set")
    assert result.solved, result.message
    assert result.initial_guess == "nn_set"
    # any model file behind `nn` (model_path): the set model through the generic provider
    from planner_scp.learning.runtime.warm_start import provider

    traj = provider("nn", str(SHIPPED))(problem)
    assert traj.is_finite() and np.allclose(traj.x[0], problem.start.as_vector())


def test_node_parameter_selects_and_validates_the_guess():
    from planner_scp.ros.guess_policy import choose_initial_guess
    from planner_scp.ros.params import validate_parameter

    assert validate_parameter("initial_guess", "nn_set") is None
    reason = validate_parameter("initial_guess", "nn_sett")
    assert reason.startswith("initial_guess") and "nn_set" in reason
    reason = validate_parameter("model_path", "/no/such/model")
    assert reason.startswith("model_path") and "does not exist" in reason
    if SHIPPED.with_suffix(".pt").exists():
        problem = _problem(2)
        _, used, note = choose_initial_guess(problem, "nn_set")
        assert used == "nn_set" and note == ""
        _, used, note = choose_initial_guess(problem, "nn", str(SHIPPED))  # set model behind the nn kind
        assert used == "nn" and note == ""
    defaults = yaml.safe_load((ROOT / "config" / "planner_scp.yaml").read_text())
    params = next(iter(defaults.values()))["ros__parameters"]
    assert params["initial_guess"] == "auto"  # the default a user should run (bench/README.md, issue 6)


def _mission(**changes) -> dict:
    data = yaml.safe_load((ROOT / "test" / "data" / "short_mission_fault.yaml").read_text())
    data.update(changes)
    return data


def test_mission_file_selects_and_validates_the_guess():
    from choreographer_sim.mission_file import MissionError, mission_from_dict
    from choreographer_sim.ros.mission import PUSHED

    m = mission_from_dict(_mission(modes={"cold": "cold", "warm": "nn_set"},
                                   defaults={"model_path": str(models_dir() / "default")}))
    assert m.modes["warm"] == "nn_set" and PUSHED["model_path"] == "plan_model_path"
    for changes, field in (({"modes": {"cold": "cold", "warm": "nn_sett"}}, "modes.warm"),
                           ({"defaults": {"initial_guess": "bogus"}}, "defaults.initial_guess"),
                           ({"defaults": {"model_path": "/no/such/model"}}, "defaults.model_path")):
        with pytest.raises(MissionError) as err:
            mission_from_dict(_mission(**changes))
        assert err.value.field == field, (changes, err.value)
        assert field.split(".")[-1] in str(err.value) or "initial guess" in str(err.value)


def test_choreographer_pushes_the_set_guess_and_model_path():
    from choreographer_sim.motion import planner_overrides, validate_parameter

    assert validate_parameter("plan_initial_guess", "nn_set") is None
    assert "nn_set" in validate_parameter("plan_initial_guess", "mlp")
    from choreographer_sim.motion import PARAMETERS

    values = {name: spec.default for name, spec in PARAMETERS.items()}
    values.update(plan_initial_guess="nn_set", plan_model_path="planner_scp/models/obstacle_set")
    assert planner_overrides(values) == {"initial_guess": "nn_set", "model_path": "planner_scp/models/obstacle_set"}


def test_multi_obstacle_category_is_reproducible():
    counts = set()
    for i in range(20):
        a = sample_problem("iss", "Obs_Multi", 1, i, 10).problem
        b = sample_problem("iss", "Obs_Multi", 1, i, 10).problem
        counts.add(len(a.obstacles))
        assert [o.lo.tolist() for o in a.obstacles] == [o.lo.tolist() for o in b.obstacles]
        for pos in (a.start.position, a.goal.position):
            assert all(o.signed_distance(pos)[0] >= a.safe_distance - 1e-9 for o in a.obstacles)
    assert counts == {2, 3}
    g = sample_problem("granite", "Obs_Multi", 1, 0, 10).problem
    assert all(o.size[2] >= 2.0 - 1e-9 for o in g.obstacles)
