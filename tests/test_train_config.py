"""motp-train in-process: fail-fast tracking check, typed train config, schedules, resume config merge,
memory warm-up before a window's first frame."""

from __future__ import annotations

import socket
import time

import pytest
import torch

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.engine.config import LRSchedule, MemorySampling
from streammotp.config_types import build
from streammotp.engine.config import TrainConfig
from streammotp.hydra_app import compose
from streammotp.train import merge_resume_config


def _compose(overrides: list[str]):
    return compose(overrides=overrides)


def test_unreachable_tracking_server_fails_at_start(tmp_path, monkeypatch):
    from streammotp.engine.mlflow_store import TrackingUnreachable
    from streammotp.train import run_training

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{port}")
    cfg = _compose([f"paths.root={tmp_path}", f"data.dataroot={tmp_path}/absent"])
    t0 = time.monotonic()
    with pytest.raises(TrackingUnreachable, match=f"127.0.0.1:{port} is unreachable"):
        run_training(cfg)
    assert time.monotonic() - t0 < 15, "the check must come before any data or model work"


def test_train_config_is_typed_and_checked():
    cfg = build(TrainConfig, {"epochs": 2, "lr_schedule": {"name": "constant"}, "betas": [0.8, 0.9]}, "train")
    assert cfg.lr_schedule == LRSchedule(name="constant") and cfg.betas == (0.8, 0.9)
    with pytest.raises(ValueError, match=r"unknown config key train\.epoch; known: \[.*'epochs'"):
        build(TrainConfig, {"epoch": 2}, "train")
    with pytest.raises(ValueError, match=r"train\.lr='fast': expected a number"):
        build(TrainConfig, {"lr": "fast"}, "train")
    with pytest.raises(ValueError, match="memory_warmup='latent'"):
        build(TrainConfig, {"memory_warmup": "latent"}, "train")
    # conf/train/default.yaml adds nothing to the schema's defaults (extensions=full turns own_assoc on)
    assert build(TrainConfig, _compose(["extensions=paper"]).train, "train") == TrainConfig()
    paper = build(TrainConfig, _compose(["train=paper"]).train, "train")
    assert (paper.epochs, paper.memory_sampling.start_epoch, paper.lr_schedule.warmup_steps) == (180, 30, 500)
    with pytest.raises(Exception, match="train.memory_sampling.ramp_epochs"):  # refused at composition
        _compose(["train.memory_sampling.ramp_epochs=soon"])


def test_memory_sampling_rises_on_a_sigmoid_from_start_epoch():
    s = MemorySampling(start_epoch=30, ramp_epochs=60, p_min=0.0)
    ps = [s.keep_prob(e) for e in range(0, 181, 5)]
    assert all(p == 0.0 for p in ps[:7]) and ps[-1] == 1.0 and s.keep_prob(90) == 1.0
    assert all(a <= b for a, b in zip(ps, ps[1:]))
    assert abs(s.keep_prob(60) - 0.5) < 1e-9  # symmetric around the middle of the ramp
    assert s.keep_prob(35) < 0.05 and s.keep_prob(85) > 0.95  # slow start and finish: a sigmoid, not a line
    assert MemorySampling(enabled=False).keep_prob(0) == 1.0
    lr = LRSchedule(warmup_steps=10, min_ratio=0.1)
    assert lr.factor(0, 100) == 0.1 and lr.factor(9, 100) == 1.0 and abs(lr.factor(100, 100) - 0.1) < 1e-12


def test_resume_merges_command_line_over_checkpoint_config():
    cfg = _compose(["train.epochs=7", "model=streammotp", "seed=3"])
    saved = {"train": {"epochs": 3, "lr": 0.1}, "model": {"dim": 16}, "seed": 1, "resume": None}
    merged = merge_resume_config(saved, cfg, ["train.epochs=7", "resume=abc", "hydra.run.dir=x"])
    assert merged.train.epochs == 7 and merged.train.lr == 0.1 and merged.model.dim == 16 and merged.seed == 1
    merged = merge_resume_config(saved, cfg, ["model=streammotp"])
    assert merged.model.dim == cfg.model.dim  # a group choice replaces the whole group


def test_resume_moves_the_checkpoints_project_paths_to_this_root(tmp_path):
    """A checkpoint written in /old/proj, resumed with paths.root=<here>: what lay in /old/proj lies here."""
    cfg = _compose([f"paths.root={tmp_path}"])
    saved = {"paths": {"root": "/old/proj", "cache": "/old/proj/.cache"}, "seed": 1,
             "data": {"dataroot": "/old/proj/data/synth", "sources": [{"dataroot": "/old/proj-b/data"}]},
             "detector": {"path": "/detections/megvii.json"}}
    merged = merge_resume_config(saved, cfg, [])
    assert merged.paths.root == str(tmp_path) and merged.paths.cache == f"{tmp_path}/.cache"
    assert merged.data.dataroot == f"{tmp_path}/data/synth"
    assert merged.data.sources[0].dataroot == "/old/proj-b/data" and merged.detector.path == "/detections/megvii.json"


def test_burn_in_fills_the_memory_before_the_window(tmp_path, tiny_dataroot, tiny_gt_det):  # noqa: F811
    from streammotp.engine.components import TrainInputs, build_components
    from streammotp.engine.distributed import DistContext

    over = ["data=nuscenes", f"data.dataroot={tiny_dataroot}", f"data.version={TINY_VERSION}",
            f"data.train_split={TINY_TRAIN}", f"data.val_split={TINY_VAL}", "data.future_len=2", "data.history_len=2",
            "detector=json", f"detector.path={tiny_gt_det}", "model.dim=16", "model.heads=2", "model.num_layers=1",
            "model.pred_layers=1", "model.neighbours=4", "model.num_modes=3", f"paths.root={tmp_path}",
            "train.online_eval=false", "train.batch_size=4", "train.burn_in_frames=3"]
    results = {}
    for warmup in ("none", "burn_in"):
        cfg = _compose(over + [f"train.memory_warmup={warmup}"])
        tcfg = build(TrainConfig, cfg.train, "train")
        torch.manual_seed(0)
        parts = build_components(TrainInputs.from_config(cfg), tcfg, DistContext(), None)
        parts.objective.eval()
        window = next(parts.batches.iterate(0, 0))
        with torch.no_grad():
            out = parts.objective(window, None)
        results[warmup] = (window.get("frame_idx")[:, 0].clone(), out["loss"].item())
        if warmup == "burn_in":
            warmed = parts.objective._burn_in(window, None)
            later = window.get("frame_idx")[:, 0] > 0
            assert later.any(), "the tiny scene must have windows that start after its first frame"
            assert not warmed.get("is_init")[later, 0].any(), "a warmed-up window must not reset its state"
            mem_mask = warmed.get(("state", "mem_mask"))[:, 0]
            assert mem_mask[later].any(), "burn-in left the memory empty"
            assert warmed.get("is_init")[~later, 0].all(), "a window at the scene start starts empty"
    assert torch.equal(results["none"][0], results["burn_in"][0])
    assert results["none"][1] != results["burn_in"][1]
