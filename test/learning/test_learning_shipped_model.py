"""The trained model shipped in planner_scp/models: loads safely, warm-starts GuSTO to convergence, and
predicts held-out solutions (problems of a seed the training set never drew) far better than the
straight line. The model is part of the package: missing, these tests fail, they do not skip."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planner_scp.files.resources import models_dir
from planner_scp.learning.offline.sampler import sample_problem

DEFAULT = models_dir() / "default"
#: the training set is seed 1 (test/data/learning_dataset_sample/README.md), the held-out evaluations
#: of bench/learning seed 1000; this one is neither
HELD_OUT_SEED = 777


def test_the_model_is_shipped():
    for suffix in (".pt", ".json"):
        assert DEFAULT.with_suffix(suffix).is_file(), f"{DEFAULT.with_suffix(suffix)} is missing from the package"
    assert (models_dir() / "default_ood.npz").is_file()


def test_shipped_model_files_are_plain_tensors_and_documented():
    import torch

    state = torch.load(DEFAULT.with_suffix(".pt"), weights_only=True)  # refuses pickled code
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    meta = json.loads(DEFAULT.with_suffix(".json").read_text())
    assert meta["architecture"]["sizes"] == [20, 256, 512, 256, 76]
    assert len(meta["inputs"]["names"]) == 20 and "no_obstacle" in meta["inputs"]
    assert meta["dataset"]["manifest_sha256"] and meta["metrics"]["rows"]["train"] > 1000
    assert DEFAULT.with_suffix(".pt").stat().st_size < 5 * 2 ** 20


def test_nn_guess_fits_any_grid_and_converges():
    from planner_scp.core.quaternion import angle_between
    from planner_scp.guesses.consistency import dynamics_defect
    from planner_scp.guesses.resolve import resolve_guess
    from planner_scp.learning.runtime.warm_start import load_cached, nn_guess
    from planner_scp.scp.gusto import plan

    model = load_cached()
    import torch

    assert torch.get_num_threads() == 1
    for n, horizon in ((40, None), (23, 60.0)):
        p = sample_problem("iss", "Trans+RotOnly", 31337, 0, num_knots=n).problem
        if horizon is not None:
            from dataclasses import replace

            p = replace(p, horizon_s=horizon)
        raw = nn_guess(p)
        assert raw.x.shape == (n + 1, 13) and raw.u.shape == (n, 6) and np.allclose(raw.t, p.times)
        guess, kind = resolve_guess("nn", p)  # what reaches the solver: the guess path's output
        assert kind == "nn"
        assert np.allclose(guess.x[0], p.start.as_vector())
        assert dynamics_defect(p, guess) <= 1e-8 < dynamics_defect(p, raw)
        assert np.linalg.norm(guess.x[-1, 0:3] - p.goal.position) <= p.goal_position_tolerance
        assert np.allclose(guess.x[-1, 3:6], 0, atol=1e-9) and np.allclose(guess.x[-1, 10:13], 0, atol=1e-9)
        assert float(angle_between(guess.x[-1, 6:10], p.goal.orientation)) <= p.goal_attitude_tolerance
        assert np.allclose(np.linalg.norm(guess.x[:, 6:10], axis=1), 1.0, atol=1e-6)
        result = plan(p, initial_guess="nn")
        assert result.initial_guess == "nn" and result.solved, result.message
    # speed is a benchmark (bench/learning/inference_bench.py, the 2 ms budget), not a timed assert;
    # here: one batch-of-one prediction is finite, has the 76 outputs and is repeatable
    features = np.zeros((1, 20))
    first = model.predict(features)
    assert first.shape == (1, 76) and np.all(np.isfinite(first))
    assert np.array_equal(model.predict(features), first)


def test_granite_and_obstacle_warm_starts_converge():
    from planner_scp.scp.gusto import plan

    for env, cat in (("granite", "Trans+RotOnly"), ("iss", "Obs_Seen")):
        p = sample_problem(env, cat, 31337, 1, num_knots=30).problem
        result = plan(p, initial_guess="nn")
        assert result.solved, f"{env}/{cat}: {result.message}"
        if env == "granite":  # the guess respects the plane
            assert np.allclose(result.initial_trajectory.x[:, 2], p.environment.plane_z)


def test_cubic_fit_represents_solutions():
    """The targets the network learns (cubics in normalised time) represent real solutions well."""
    from planner_scp.learning.offline.dataset import load
    from planner_scp.learning.offline.train import build_targets, trajectory_errors

    data = load(Path(__file__).resolve().parents[1] / "data" / "learning_dataset_sample")
    _, targets = build_targets(data)
    fit = trajectory_errors(data, targets)
    assert fit["position_rms_m"] < 0.05 and fit["attitude_rms_rad"] < 0.05


@pytest.mark.parametrize(("env", "category"), [("iss", "Trans+RotOnly"), ("iss", "Obs_Seen"),
                                               ("granite", "Trans+RotOnly"), ("granite", "Obs_Seen")])
def test_shipped_model_predicts_held_out_solutions_better_than_cold(env, category):
    """Held-out problems (seed 777) solved cold by GuSTO at the training grid (N = 40): the network's
    guess is far nearer those solutions than the straight line, in position and in attitude (RMS over
    the knots)."""
    from planner_scp.core.quaternion import angle_between
    from planner_scp.guesses.cold import cold_guess
    from planner_scp.learning.runtime.warm_start import nn_guess
    from planner_scp.scp.gusto import plan

    nn_err, cold_err = [], []
    for i in range(6):
        p = sample_problem(env, category, HELD_OUT_SEED, i, num_knots=40).problem
        sol = plan(p, initial_guess="cold")
        assert sol.solved, sol.message
        x = sol.trajectory.x
        for guess, out in ((nn_guess(p), nn_err), (cold_guess(p), cold_err)):
            pos = np.sqrt(np.mean(np.sum((guess.x[:, :3] - x[:, :3]) ** 2, axis=1)))
            att = np.sqrt(np.mean(np.asarray(angle_between(guess.x[:, 6:10], x[:, 6:10])) ** 2))
            out.append((pos, att))
    nn_pos, nn_att = np.mean(nn_err, axis=0)
    cold_pos, cold_att = np.mean(cold_err, axis=0)
    assert nn_pos < 0.5 * cold_pos, (nn_pos, cold_pos)
    assert nn_att < 0.7 * cold_att, (nn_att, cold_att)
