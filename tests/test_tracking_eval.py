"""The evaluation path end to end: Kalman baseline quality with GT detections (checked by the devkit),
and `motp-eval` on a real `motp-train` checkpoint: files the devkit and `motp-score` accept, and an
MLflow eval run linked to its training run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from streammotp.tracking.config import EvalConfig
from streammotp.tracking.evaluate import evaluate_baseline
from tracking_fixtures import synth_store

REPO = Path(__file__).resolve().parents[1]
TINY_MODEL = ["model.dim=16", "model.heads=2", "model.num_layers=1", "model.pred_layers=1", "model.neighbours=4",
              "model.num_modes=3"]


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("MLFLOW_TRACKING_URI", "STREAMMOTP_HOME")}
    env.update(OMP_NUM_THREADS="1", MLFLOW_DISABLE_TELEMETRY="true", PYTHONUNBUFFERED="1")
    return env


def _kalman_cfg(**kw) -> EvalConfig:
    from streammotp.tracking.kalman import kalman_preset

    return EvalConfig(kalman=kalman_preset("legacy"), **kw)


def devkit_tracking(dataroot: Path, split: str, results: Path, out: Path) -> dict:
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.tracking.evaluate import TrackingEval

    ev = TrackingEval(config_factory("tracking_nips_2019"), str(results), split, str(out),
                      nusc_version="v1.0-trainval", nusc_dataroot=str(dataroot), verbose=False)
    return ev.main()


def test_kalman_baseline_with_gt_detections_reaches_amota_095(synth_dataroot, tmp_path):
    store = synth_store(synth_dataroot, "gt", cache=tmp_path / "cache", splits=("synth_val",))
    # GT detections have no false positives to confirm away: min_hits=1 (with 2 every track loses its
    # first frame, which on this short val scene alone costs ~0.15 AMOTA)
    cfg = _kalman_cfg(export_devkit=False)
    cfg.kalman["min_hits"] = 1
    metrics = evaluate_baseline(store, "synth_val", cfg, out_dir=tmp_path / "out")
    official = devkit_tracking(synth_dataroot, "synth_val", tmp_path / "out" / "tracking_results.json", tmp_path / "dk")
    assert official["amota"] >= 0.95
    assert metrics["amota"] == pytest.approx(official["amota"], abs=1e-3)
    assert metrics["ids"] == official["ids"]
    pred = json.loads((tmp_path / "out" / "predictions.json").read_text())
    assert pred["meta"] == {"dt": 0.5, "horizon": 12, "k": 6, "method": "kalman"}
    assert np.isfinite(metrics["minade_k6_3s"]) and metrics["minade_k6_3s"] < metrics["minade_k1_3s"] + 1e-9


def test_one_step_needs_the_challenge_agent_list_and_keeps_only_its_agents(synth_dataroot, tmp_path):
    store = synth_store(synth_dataroot, "gt", cache=tmp_path / "cache", splits=("synth_val",))
    evaluate_baseline(store, "synth_val", _kalman_cfg(setting="one_step", score=False, export_devkit=False),
                      out_dir=tmp_path / "out")
    pred = json.loads((tmp_path / "out" / "predictions.json").read_text())
    assert pred["meta"]["horizon"] == 6
    agents = json.loads((synth_dataroot / "maps" / "prediction" / "prediction_scenes.json").read_text())
    allowed_samples = {e.split("_", 1)[1] for v in agents.values() for e in v}
    with_pred = {s for s, v in pred["results"].items() if v}
    assert with_pred and with_pred <= allowed_samples
    tracked = json.loads((tmp_path / "out" / "tracking_results.json").read_text())["results"]
    assert sum(map(len, tracked.values())) > sum(map(len, pred["results"].values()))


class _StandStill:
    """A third tracker, written against ``SceneTracker`` only: every detection a new track, one future
    standing still."""

    num_modes, future_len = 1, 4

    def reset(self) -> None:
        self.frames = 0

    def step(self, frame):
        from streammotp.tracking.boxes import TrackedBoxes, frame_detections

        d = frame_detections(frame)
        n = len(d)
        self.frames += 1
        modes = np.repeat(d.xyz[:, None, None, :2], self.future_len, axis=2)
        return TrackedBoxes(d.xyz, d.wlh, d.yaw, d.vel, d.cls, d.score, np.arange(n) + 1000 * self.frames, d.slot,
                            modes=modes, probs=np.ones((n, 1)))

    def counters(self) -> dict[str, float]:
        return {"stand_still_frames": float(self.frames)}


def test_a_third_tracker_needs_only_the_scene_tracker_protocol(synth_dataroot, tmp_path):
    from streammotp.tracking.evaluate import evaluate_tracker

    store = synth_store(synth_dataroot, "gt", cache=tmp_path / "cache", splits=("synth_val",))
    metrics, files = evaluate_tracker(_StandStill(), store, "synth_val", EvalConfig(score=False, export_devkit=False),
                                      tmp_path / "out", method="stand_still")
    pred = json.loads(files["predictions"].read_text())
    assert pred["meta"] == {"dt": 0.5, "horizon": 4, "k": 1, "method": "stand_still"}  # cut to its future_len
    entries = [e for v in pred["results"].values() for e in v]
    assert entries and all(np.shape(e["modes"]) == (1, 4, 2) for e in entries)
    assert metrics["stand_still_frames"] > 0  # its counters are reported beside the metrics


@pytest.mark.slow
def test_motp_eval_on_a_trained_checkpoint_end_to_end(synth_dataroot, tmp_path):
    root = tmp_path / "home"
    common = [f"data.dataroot={synth_dataroot}", "detector=gt", f"paths.root={root}", "logger.heartbeat_s=5"]
    train = subprocess.run(
        [sys.executable, "-m", "streammotp.train", *common, *TINY_MODEL, "train.epochs=1", "train.steps_per_epoch=2",
         "train.batch_size=2", "train.progress=false", "train.threads=1", "train.online_eval=false",
         "train.lr_schedule.warmup_steps=1", f"hydra.run.dir={root}/runs/train", "logger.run_name=train-tiny"],
        capture_output=True, text=True, env=_env(), timeout=300)
    assert train.returncode == 0, train.stderr[-3000:]

    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{root / 'mlflow.db'}")
    exp = client.get_experiment_by_name("streammotp")
    train_run = client.search_runs([exp.experiment_id], "tags.`streammotp.kind` = 'train'")[0]

    out = tmp_path / "eval"
    ev = subprocess.run(
        [sys.executable, "-m", "streammotp.evaluate", *common, f"ckpt={train_run.info.run_id}",
         f"eval.out_dir={out}", "eval.birth_score=0.1", f"hydra.run.dir={root}/runs/eval"],
        capture_output=True, text=True, env=_env(), timeout=300)
    assert ev.returncode == 0, ev.stderr[-3000:]
    for name in ("tracking_results.json", "predictions.json", "predictions_devkit.json", "metrics.json"):
        assert (out / name).is_file(), name

    # the devkit's tracking evaluation accepts the submission; motp-score agrees with it
    official = devkit_tracking(synth_dataroot, "synth_val", out / "tracking_results.json", tmp_path / "dk")
    score = subprocess.run(
        [sys.executable, "-m", "streammotp.evaluation.cli", "--dataroot", str(synth_dataroot), "--version",
         "v1.0-trainval", "--split", "synth_val", "--results", str(out / "tracking_results.json"),
         "--predictions", str(out / "predictions.json"), "--classes", "vehicle", "--json"],
        capture_output=True, text=True, env=_env(), timeout=120)
    assert score.returncode == 0, score.stderr[-2000:]
    ours = json.loads(score.stdout.strip().splitlines()[-1])
    assert ours["amota"] == pytest.approx(official["amota"], abs=1e-3)
    logged = json.loads((out / "metrics.json").read_text())
    assert logged["amota"] == pytest.approx(ours["amota"], abs=1e-9)
    # the class set and tp_recall travel with the prediction metrics: Setting 2 scores vehicles only
    assert (logged["pred_classes"], logged["tp_recall"]) == ("vehicle", None) == (ours["pred_classes"], ours["tp_recall"])
    assert logged["minade_k6_6s"] == pytest.approx(ours["minade_k6_6s"], abs=1e-9)

    # the devkit's prediction classes accept the challenge-format export
    from nuscenes.eval.prediction.data_classes import Prediction

    entries = json.loads((out / "predictions_devkit.json").read_text())
    assert entries, "no scored prediction pair was exported"
    for e in entries:
        p = Prediction.deserialize(e)
        assert p.prediction.shape == (3, 12, 2)

    # the eval run is linked to its training run and holds metrics + both files
    runs = client.search_runs([exp.experiment_id], "tags.`streammotp.kind` = 'eval'")
    assert len(runs) == 1
    run = runs[0]
    assert run.data.tags["streammotp.train_run_id"] == train_run.info.run_id
    assert run.info.run_name == (f"eval streammotp {synth_dataroot.name}/synth_val gt multi_step "
                                 f"ckpt={train_run.info.run_id[:8]} eval.birth_score=0.1")
    assert {k: run.data.tags[f"streammotp.{k}"] for k in ("method", "dataset", "split", "detector", "setting",
                                                          "pred_classes", "tp_recall")} == {
        "method": "streammotp", "dataset": synth_dataroot.name, "split": "synth_val", "detector": "gt",
        "setting": "multi_step", "pred_classes": "vehicle", "tp_recall": "none"}
    listed = subprocess.run([sys.executable, "-m", "streammotp.experiments.runs_cli", "--root", str(root), "--kind",
                             "eval", "--format", "csv"], capture_output=True, text=True, env=_env(), timeout=120)
    assert listed.returncode == 0, listed.stderr[-2000:]
    header, row = listed.stdout.strip().splitlines()
    assert dict(zip(header.split(","), row.split(",")))["classes"] == "vehicle"
    assert run.data.metrics["amota"] == pytest.approx(ours["amota"], abs=1e-9)
    arts = {a.path for a in client.list_artifacts(run.info.run_id, "results")}
    assert {"results/tracking_results.json", "results/predictions.json"} <= arts
    figures = [a.path for a in client.list_artifacts(run.info.run_id, "figures")]
    assert figures and all(p.endswith(".png") for p in figures), "motp-eval logs BEV figures on its eval run"
