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


def have_mini() -> bool:
    return (MINI_DATAROOT / "v1.0-mini" / "scene.json").exists()


REAL_VARIANT = (pytest.mark.shared, pytest.mark.synthetic_twin)
"""The marks of a real-data parameter of a test whose other parameters run on synthesized data."""
_TWINS = pytest.StashKey[int]()


@pytest.hookimpl(trylast=True)  # after -k / -m: a twin they deselect leaves its real-data variant to skip
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Without ../shared, deselect (not skip) each real-data variant marked ``synthetic_twin`` whose twin
    on synthesized data was collected: the same check runs there. ``synthetic_twin("name")`` names the
    twin test function of the module; bare, the twin is the same function's unmarked parameters. A
    variant whose twin is not collected (a ``-k`` or node-id selection) stays, and skips."""
    if have_mini():
        return
    functions = [item for item in items if isinstance(item, pytest.Function)]
    marked = [item for item in functions if item.get_closest_marker("synthetic_twin")]
    if not marked:
        return
    unmarked = {(item.module.__name__, item.originalname) for item in functions
                if not item.get_closest_marker("synthetic_twin")}
    twinned = []
    for item in marked:
        args = item.get_closest_marker("synthetic_twin").args
        twin = args[0] if args else item.originalname
        if not callable(getattr(item.module, twin, None)):
            raise pytest.UsageError(f"{item.nodeid}: its synthetic_twin {twin!r} is no function of the module")
        if (item.module.__name__, twin) in unmarked:
            twinned.append(item)
    if twinned:
        config.hook.pytest_deselected(items=twinned)
        gone = set(twinned)
        items[:] = [item for item in items if item not in gone]
        config.stash[_TWINS] = len(twinned)


def pytest_sessionfinish(session: pytest.Session) -> None:
    """An xdist worker hands its count of deselected variants to the controller, which prints it."""
    out = getattr(session.config, "workeroutput", None)
    if out is not None:
        out["synthetic_twins"] = session.config.stash.get(_TWINS, 0)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error) -> None:
    n = getattr(node, "workeroutput", {}).get("synthetic_twins", 0)
    node.config.stash[_TWINS] = max(node.config.stash.get(_TWINS, 0), n)


def pytest_terminal_summary(terminalreporter, config: pytest.Config) -> None:
    if config.stash.get(_TWINS, 0):
        terminalreporter.write_line(f"{config.stash[_TWINS]} real-data variants deselected ({MINI_DATAROOT} is "
                                    "absent): their twins on synthesized data stand in for them")


@pytest.fixture(scope="session")
def mini_dataroot() -> Path:
    """The nine real nuScenes-mini keyframe scenes in ../shared; skips when absent (a user's clone)."""
    if not have_mini():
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
