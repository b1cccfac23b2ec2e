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


def test_unknown_environment_is_ood_and_auto_drops_an_ood_network_guess(tmp_path):
    """The shipped detector, unmocked: a problem it accepts in the ISS keeps the network's candidate in
    ``auto``; the very same problem in an environment the detector was never fitted for (the ISS file
    under another name) is out of distribution, and ``auto`` offers only its own candidates."""
    from dataclasses import replace

    from planner_scp.files.environment import load_environment
    from planner_scp.files.resources import config_dir

    det = ood.default_detector()
    assert det is not None
    seen = next(s.problem for s in sample_set("iss", ("Obs_Seen",), 20, seed=4242, num_knots=10)
                if not det.is_ood(s.problem))
    kinds = [k for k, _ in auto_guess.candidates(seen)]
    assert "nn" in kinds  # in distribution: the network is a candidate
    text = (config_dir() / "environments" / "iss.yaml").read_text().replace("name: iss\n", "name: iss_unfitted\n", 1)
    (tmp_path / "iss_unfitted.yaml").write_text(text)
    elsewhere = replace(seen, environment=load_environment(tmp_path / "iss_unfitted.yaml"))
    assert elsewhere.environment.name == "iss_unfitted"
    assert det.is_ood(elsewhere) and det.problem_score(elsewhere) == np.inf
    kinds = [k for k, _ in auto_guess.candidates(elsewhere)]
    assert "nn" not in kinds and {"cold", "geometric"} <= set(kinds)


def test_shipped_detector_loads_and_keeps_training_problems():
    det = ood.default_detector()
    assert det is not None and set(det.detectors) == {"iss", "granite"}
    probs = [s.problem for s in sample_set("iss", ("Trans+RotOnly",), 20, seed=4242, num_knots=10)]
    assert np.mean([det.is_ood(p) for p in probs]) <= 0.1
