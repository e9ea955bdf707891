"""Shared pytest fixtures. Fixtures that build data are session-scoped and shared between xdist workers."""

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from filelock import FileLock

SHARED = Path(__file__).resolve().parents[2] / "shared"
MINI_DATAROOT = SHARED / "data" / "nuscenes-mini-keyframes"
SYNTH_VERSION = "v1.0-trainval"


@pytest.fixture(scope="session")
def mini_dataroot() -> Path:
    """The nine real nuScenes-mini keyframe scenes in ../shared; skips when absent (a user's clone)."""
    if not (MINI_DATAROOT / "v1.0-mini" / "scene.json").exists():
        pytest.skip("../shared/data/nuscenes-mini-keyframes is absent")
    return MINI_DATAROOT


def _session_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder shared by all xdist workers of this test session (the session's own base temp dir)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def build_synth(tmp_path_factory: pytest.TempPathFactory, name: str, overrides: list[str]) -> Path:
    """Run `motp-data synth` once per session for (name, overrides); other workers wait and reuse it."""
    from streammotp.world.cli import main

    root = _session_dir(tmp_path_factory)
    out = root / f"synth-{name}"
    done = out / ".complete"
    stamp = " ".join(overrides)
    with FileLock(str(root / f"synth-{name}.lock")):
        if not done.exists() or done.read_text() != stamp:
            if out.exists():
                shutil.rmtree(out)
            rc = main([f"out={out}", "progress=false", *overrides])
            assert rc == 0, f"motp-data synth {overrides} failed with exit code {rc}"
            done.write_text(stamp)
    return out


@pytest.fixture(scope="session")
def synth_dataroot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A synthetic dataroot: 3 scenes of 40 keyframes (1 `synth_train` + 1 `synth_tune` + 1 `synth_val`),
    version v1.0-trainval, with detections/{gt,centerpoint,megvii}.json. Built once per session (~8 s)."""
    return build_synth(tmp_path_factory, "tiny", ["synth.seed=0", "synth.num_train_scenes=2", "synth.num_tune_scenes=1",
                                                  "synth.num_val_scenes=1"])


@pytest.fixture(scope="session")
def synth_dataroot_small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bigger synthetic dataroot: 4 train + 1 tune + 2 val scenes of 40 keyframes (~10 s to build)."""
    return build_synth(tmp_path_factory, "small", ["synth.seed=0", "synth.num_train_scenes=5", "synth.num_tune_scenes=1",
                                                   "synth.num_val_scenes=2"])


@pytest.fixture(scope="session")
def synth_dataroot_factory(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """Build (once per session and arguments) a synthetic dataroot: ``factory(name, "synth.seed=3", ...)``."""
    def make(name: str, *overrides: str) -> Path:
        return build_synth(tmp_path_factory, name, list(overrides))
    return make


@pytest.fixture(scope="session")
def mlflow_db_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An empty embedded MLflow store, made once per session (its schema takes 5-20 s to create): copy it
    to ``<project>/mlflow.db`` to start a project's store."""
    from streammotp.engine import mlflow_store as ms

    root = _session_dir(tmp_path_factory) / "mlflow-template"
    with FileLock(str(root) + ".lock"):
        if not (root / "mlflow.db").exists():
            ms.connect(ms.resolve_store(root))
    return root / "mlflow.db"


@pytest.fixture
def in_process(monkeypatch):
    """``motp-train`` composed and run inside this process (a resume needs no fresh interpreter);
    restores the process-wide torch settings the trainer changes."""
    import torch
    from streammotp.hydra_app import compose
    from streammotp.train import run_training

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()

    def run(overrides: list[str]) -> dict:
        cfg = compose(overrides=overrides)
        return run_training(cfg, overrides)

    yield run
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(det)
