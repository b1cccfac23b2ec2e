"""Learning pipeline on tiny datasets: shards and resume, Dask on loopback, training, model files, evaluation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner_scp.learning.offline import dataset as ds

TINY = ds.DatasetSpec(plan=(("iss", "Trans+RotOnly", 24), ("granite", "Obs_Seen", 6)), seed=5, num_knots=8,
                      shard_size=4)


class Interrupt(Exception):
    pass


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "tiny"
    ds.generate(path, TINY, jobs=1, progress=False)
    return path


def test_shards_resume_after_interrupted_run(tmp_path, tiny_dataset):
    path = tmp_path / "ds"
    seen = []

    def kill_after_two(task):
        seen.append(task)
        if len(seen) == 2:
            raise Interrupt  # the driver dies with shards still to do

    with pytest.raises(Interrupt):
        ds.generate(path, TINY, jobs=1, progress=False, on_shard=kill_after_two)
    assert len(list(path.glob("*.npz"))) == 2
    (path / ".iss-transrot-000008-000012.abc.tmp").write_bytes(b"half a shard")  # a write cut short by the kill
    report = ds.generate(path, TINY, jobs=1, progress=False)
    assert report.shards_skipped == 2 and report.shards_written == len(TINY.shards()) - 2
    assert not list(path.glob(".*.tmp"))
    data = ds.load(path, solved_only=False)
    keys = list(zip(data["environment"], data["category"], data["index"], strict=True))
    assert len(keys) == len(set(keys)) == 30  # every problem exactly once
    ref = ds.load(tiny_dataset, solved_only=False)
    order = np.lexsort((data["index"], data["category"], data["environment"]))
    ref_order = np.lexsort((ref["index"], ref["category"], ref["environment"]))
    assert np.allclose(data["features"][order], ref["features"][ref_order])
    manifest = json.loads((path / "manifest.json").read_text())
    assert manifest["num_knots"] == 8 and manifest["solver"]["config"]["max_iterations"] > 0
    assert manifest["package_version"]
    with pytest.raises(ValueError, match="other settings"):
        ds.generate(path, ds.DatasetSpec(plan=TINY.plan, seed=6, num_knots=8, shard_size=4), jobs=1, progress=False)


def test_failed_solves_recorded_but_not_for_training(tmp_path):
    spec = ds.DatasetSpec(plan=(("iss", "Trans+RotOnly", 3),), seed=5, num_knots=8, shard_size=3,
                          solver={"max_iterations": 1})
    ds.generate(tmp_path, spec, jobs=1, progress=False)
    everything = ds.load(tmp_path, solved_only=False)
    assert len(everything) == 3 and set(everything["status"]) == {"max_iterations"}
    assert len(ds.load(tmp_path, solved_only=True)) == 0


def test_dask_cluster_on_loopback(tmp_path, tiny_dataset):
    distributed = pytest.importorskip("distributed")
    spec = ds.DatasetSpec(plan=(("iss", "Trans+RotOnly", 8),), seed=5, num_knots=8, shard_size=4)
    with distributed.LocalCluster(host="127.0.0.1", n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None, protocol="tcp") as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        report = ds.generate(tmp_path, spec, scheduler=cluster.scheduler_address, progress=False)
    assert report.shards_written == 2
    got = ds.load(tmp_path, solved_only=False)
    ref = ds.load(tiny_dataset, solved_only=False)
    ref = ref.subset((ref["environment"] == "iss") & (ref["index"] < 8))
    a, b = np.argsort(got["index"]), np.argsort(ref["index"])
    assert np.array_equal(got["status"][a], ref["status"][b])
    assert np.allclose(got["x"][a], ref["x"][b], atol=1e-5)


def test_training_reduces_validation_loss_and_model_round_trips(tmp_path, tiny_dataset):
    from planner_scp.learning.offline.train import TrainConfig, train
    from planner_scp.learning.runtime.model import WarmStartModel

    settings = {"epochs": 40, "patience": 40, "batch_size": 8, "val_fraction": 0.2, "test_fraction": 0.0, "threads": 1}
    plain = train(tiny_dataset, None, TrainConfig(prior=False, **settings))  # the coefficients themselves
    val = [h["val_mse"] for h in plain.history]
    assert plain.history[0]["epoch"] == -1  # the untrained network's loss comes first
    assert min(val[1:]) < 0.5 * val[0]
    result = train(tiny_dataset, tmp_path / "m", TrainConfig(**settings))  # residual from the analytic prior
    # the residual fits its training set; its validation loss on six samples is the prior's own (one of
    # them, a detour the stall restart solved, lies far from every training sample)
    fit = [h["train_mse"] for h in result.history]
    assert min(fit[1:]) < 0.5 * fit[0]
    assert all(np.isfinite(h["val_mse"]) for h in result.history)
    loaded = WarmStartModel.load(tmp_path / "m")
    feats = ds.load(tiny_dataset)["features"]
    assert np.array_equal(loaded.predict(feats), result.model.predict(feats))
    meta = json.loads((tmp_path / "m.json").read_text())
    assert meta["dataset"]["manifest_sha256"] == ds.manifest_sha256(tiny_dataset)
    assert len(meta["normalisation"]["output_mean"]) == 76 and meta["architecture"]["sizes"] == [20, 256, 512, 256, 76]
    # the weights file must match its sidecar
    raw = bytearray((tmp_path / "m.pt").read_bytes())
    raw[-20] ^= 0xFF
    (tmp_path / "m.pt").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="does not match"):
        WarmStartModel.load(tmp_path / "m")


def test_evaluate_writes_paired_table(tmp_path, tiny_dataset):
    from planner_scp.learning.offline.evaluate import EvalConfig, evaluate, load_rows
    from planner_scp.learning.offline.train import TrainConfig, train

    train(tiny_dataset, tmp_path / "m", TrainConfig(epochs=3, patience=3, threads=1))
    # N = 10: the auto verdict pairs auto with cold, so cold must solve an Obs_2 instance (at N = 8 the first
    # one's converged plan fails the independent check's dense keep-in test by 6 mm)
    config = EvalConfig(environments=("iss",), categories=("TransOnly", "Obs_OOD", "Obs_2"), per_category=2,
                        num_knots=10, model=str(tmp_path / "m"), shard_size=2, bootstrap=200)
    report = evaluate(tmp_path / "ev", config, jobs=1, progress=False)
    results = json.loads((tmp_path / "ev" / "results.json").read_text())
    group = results["groups"]["iss/TransOnly"]
    assert set(group["methods"]) == {"cold", "cold_flight", "warm", "warm_primal", "prior", "oracle", "fit", "auto",
                                     "nn_set"}
    assert "reduction_of_mean_ci95" in group["vs_cold"]["warm"]["qp_iterations"]
    # the flight baseline (zero duals) is a separate comparison, paired on the same instances
    flight = group["vs_cold_flight"]["warm"]["qp_iterations"]
    rows = [r for r in load_rows(tmp_path / "ev") if r["category"] == "TransOnly"]
    cf = np.array([r["cold_flight"]["qp_iterations"] for r in rows], float)
    w = np.array([r["warm"]["qp_iterations"] for r in rows], float)
    assert flight["reduction_of_mean"] == pytest.approx(1 - w.mean() / cf.mean())
    assert "iss/TransOnly" in results["bar"] and "vs_cold_flight" in results["bar"]["iss/TransOnly"]
    assert "| iss/Obs_OOD | warm |" in report.markdown
    # issue 6: auto's pick is recorded per instance and counted; its never-worse share is paired per instance
    hard = [r for r in load_rows(tmp_path / "ev") if r["category"] == "Obs_2"]
    assert len(hard) == 2 and all(r["auto"]["guess"].startswith("auto:") for r in hard)
    assert sum(results["groups"]["iss/Obs_2"]["methods"]["auto"]["picks"].values()) == 2
    pairs = [r for r in hard if r["cold"]["status"] == "solved"]
    c = np.array([r["cold"]["qp_iterations"] for r in pairs], float)
    a = np.array([r["auto"]["qp_iterations"] for r in pairs], float)
    failed = np.array([r["auto"]["status"] != "solved" for r in pairs])
    verdict = results["auto_bar"]["iss/Obs_2"]
    assert verdict["share_worse_5pct"] == pytest.approx(np.mean((a > 1.05 * c) | failed))
    assert verdict["never_worse_pass"] == (verdict["share_worse_5pct"] <= 0.05)
    assert results["auto_bar"]["iss/Obs_OOD"]["cut_required"] == pytest.approx(0.30)
    assert "| iss/Obs_2 |" in report.markdown and "never hurt (issue 6)" in report.markdown
    assert (tmp_path / "ev" / "instances.csv").read_text().count("\n") == 7
    again = evaluate(tmp_path / "ev", config, jobs=1, progress=False)  # resumes: nothing left to solve
    assert again.summary["groups"]["iss/TransOnly"]["instances"] == 2
    # rows solved by other code are not resumed into (the fingerprint of the sources that solved them)
    settings = json.loads((tmp_path / "ev" / "config.json").read_text())
    settings["code_sha256"] = "0" * 16
    (tmp_path / "ev" / "config.json").write_text(json.dumps(settings))
    with pytest.raises(ValueError, match="rows solved by other planner_scp code"):
        evaluate(tmp_path / "ev", config, jobs=1, progress=False)
    # ...but their report can be rebuilt, and keeps the fingerprint of the code that solved them
    evaluate(tmp_path / "ev", config, jobs=1, progress=False, report_only=True)
    kept = json.loads((tmp_path / "ev" / "config.json").read_text())
    assert kept["code_sha256"] == "0" * 16 and kept["report_code_sha256"] != "0" * 16


def test_evaluate_refuses_a_harder_set_outside_the_iss(tmp_path):
    from planner_scp.learning.offline.evaluate import EvalConfig, evaluate

    with pytest.raises(ValueError, match="iss environment only"):
        evaluate(tmp_path / "ev", EvalConfig(environments=("granite",), categories=("Obs_2",), per_category=1),
                 jobs=1, progress=False)


def test_evaluate_refusals_are_one_line_without_traceback_from_the_cli(tmp_path, capsys):
    """A directory holding another run's rows, or a set that does not exist: exit 2, one line naming the field."""
    from planner_scp.cli import main

    assert main(["evaluate", "-o", str(tmp_path / "ev"), "--env", "granite", "--category", "Obs_2",
                 "--per-category", "1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "invalid input: category:" in err and "Traceback" not in err
    (tmp_path / "old" / "rows").mkdir(parents=True)
    (tmp_path / "old" / "rows" / "iss-TransOnly-0.json").write_text("[]")
    (tmp_path / "old" / "config.json").write_text(json.dumps({"config": {"seed": 7}, "weights_sha256": "x"}))
    assert main(["evaluate", "-o", str(tmp_path / "old"), "--env", "iss", "--category", "TransOnly",
                 "--per-category", "1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "invalid input: output:" in err and "other settings" in err


def test_cli_registers_subcommands():
    from planner_scp.cli import build_parser

    parser = build_parser()
    for cmd in ("dataset", "train", "evaluate"):
        args = parser.parse_args([cmd, "x", "-o", "y"] if cmd == "train" else
                                 [cmd, "-o", "y"] if cmd == "evaluate" else [cmd, "x"])
        assert callable(args.func)


def test_compare_pairs_over_the_instances_the_baseline_solved():
    from planner_scp.learning.offline.evaluate import compare

    def run(qp, status="solved"):
        return {"status": status, "cost": 1.0, "scp_iterations": 2, "qp_iterations": qp, "solve_time_s": 0.1}

    rows = [{"cold": run(1000), "warm": run(400)}, {"cold": run(2000), "warm": run(1000)},
            {"cold": run(40000, "failed"), "warm": run(40000, "failed")}, {"cold": run(1000), "warm": run(3000, "failed")}]
    out = compare(rows, "warm", reps=50)
    assert out["instances"] == 3 and out["baseline_failed"] == 1
    # the method's own failure stays in; the instance cold failed does not
    assert out["qp_iterations"]["reduction_of_mean"] == pytest.approx(1 - (400 + 1000 + 3000) / (1000 + 2000 + 1000))
    assert out["reduction_of_mean_all_instances"] == pytest.approx(1 - 44400 / 44000)
    assert out["qp_iterations"]["share_worse"] == pytest.approx(1 / 3)
    # a failure where cold solved is worse whatever its iteration count (here fewer than cold's)
    rows[1]["warm"] = run(1500, "max_iterations")
    out = compare(rows, "warm", reps=50)
    assert out["qp_iterations"]["share_worse"] == pytest.approx(2 / 3)
    assert out["qp_iterations"]["share_worse_5pct"] == pytest.approx(2 / 3)
