"""The warm start's out-of-distribution detector and its use by ``auto``."""

import numpy as np

from planner_scp.guesses import auto as auto_guess
from planner_scp.learning.offline.ood_fit import fit_per_environment
from planner_scp.learning.offline.sampler import sample_set
from planner_scp.learning.runtime import ood
from planner_scp.learning.runtime.features import encode


def _features(env, cat, n, seed):
    return np.stack([encode(s.problem)[0] for s in sample_set(env, (cat,), n, seed=seed, num_knots=10)])


def test_calibrated_threshold_flags_ood_obstacles_not_training_ones(tmp_path):
    train = _features("iss", "Obs_Seen", 400, 1)
    dets = fit_per_environment(train, np.array(["iss"] * len(train)), quantile=0.95)
    dets.save(tmp_path / "d.npz")
    again = ood.OODDetectorSet.load(tmp_path / "d.npz")
    det = again.detectors["iss"]
    assert det.threshold == dets.detectors["iss"].threshold and det.reference.shape[1] == 20
    seen = det.score(_features("iss", "Obs_Seen", 60, 99))
    unseen = det.score(_features("iss", "Obs_OOD", 60, 99))
    assert np.mean(seen > det.threshold) < 0.2  # ~5 % by calibration (held-out problems, small sample)
    assert np.mean(unseen > det.threshold) > np.mean(seen > det.threshold) + 0.2
    assert np.median(unseen) > np.median(seen)


def test_unknown_environment_is_ood_and_auto_drops_an_ood_network_guess(iss_obstacle, monkeypatch):
    empty = ood.OODDetectorSet({})
    assert empty.is_ood(iss_obstacle)
    monkeypatch.setattr(ood, "default_detector", lambda path=None: empty)
    kinds = [k for k, _ in auto_guess.candidates(iss_obstacle)]
    assert "nn" not in kinds and {"cold", "geometric"} <= set(kinds)


def test_shipped_detector_loads_and_keeps_training_problems():
    det = ood.default_detector()
    assert det is not None and set(det.detectors) == {"iss", "granite"}
    probs = [s.problem for s in sample_set("iss", ("Trans+RotOnly",), 20, seed=4242, num_knots=10)]
    assert np.mean([det.is_ood(p) for p in probs]) <= 0.1
