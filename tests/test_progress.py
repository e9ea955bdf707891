"""Progress off a terminal: a training run and a synthesis whose output is a pipe (a log, a sweep)
write plain progress lines every N steps, not tqdm's carriage-return bar refreshes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.progress import Progress


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.update(OMP_NUM_THREADS="1", MLFLOW_DISABLE_TELEMETRY="true", PYTHONUNBUFFERED="1")
    return env


def _run(module: str, args: list[str]) -> str:
    r = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, env=_env(), timeout=180)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    return out


@pytest.mark.slow
def test_training_off_a_terminal_writes_step_lines_not_bars(tiny_dataroot, tiny_gt_det, tmp_path):  # noqa: F811
    out = _run("streammotp.train", [
        "data=nuscenes", f"data.dataroot={tiny_dataroot}", f"data.version={TINY_VERSION}",
        f"data.train_split={TINY_TRAIN}", f"data.val_split={TINY_VAL}", "data.future_len=2", "data.history_len=2",
        "detector=json", f"detector.path={tiny_gt_det}", "model.dim=16", "model.heads=2", "model.num_layers=1",
        "model.pred_layers=1", "model.neighbours=4", "model.num_modes=3", "train.epochs=2", "train.batch_size=2",
        "train.progress=true", "train.progress_every=1", "train.online_eval=false",
        "logger.enabled=false", f"paths.root={tmp_path}", f"hydra.run.dir={tmp_path}/run"])
    assert "\r" not in out, "a carriage-return bar line reached the captured output"
    steps = re.findall(r"epoch (\d)/2 step (\d)/2 loss=\S+ \(", out)  # the tiny data: 2 batches per epoch
    assert steps == [("1", "1"), ("1", "2"), ("2", "1"), ("2", "2")], out[-3000:]
    assert re.search(r"epoch 2/2 .*loss=", out), "the epoch summary line is still logged"


@pytest.mark.slow  # a subprocess: its imports take most of it
def test_synthesis_off_a_terminal_writes_scene_lines(tmp_path: Path):
    out = _run("streammotp.world.cli", [f"out={tmp_path / 's'}", "progress=true", "progress_every=2",
                                        "synth.num_train_scenes=3", "synth.num_tune_scenes=0", "synth.num_val_scenes=0",
                                        "synth.frames_per_scene=4", "synth.detectors=[gt]"])
    assert "\r" not in out
    assert re.findall(r"synth scenes (\d)/3 ", out) == ["2", "3"], out


def test_progress_lines_every_n_and_at_the_end_none_when_disabled():
    lines: list[str] = []
    bar = Progress(5, "work", 2, lines.append, initial=1)
    for _ in range(4):
        bar.update(1, loss="0.5")
    bar.close()
    assert [ln.split(" (")[0] for ln in lines] == ["work 2/5 loss=0.5", "work 4/5 loss=0.5", "work 5/5 loss=0.5"]
    quiet: list[str] = []
    for enabled, every in ((False, 1), (True, 0)):
        bar = Progress(3, "work", every, quiet.append, enabled=enabled)
        for _ in range(3):
            bar.update()
    assert quiet == []
