"""A project folder copied with ``cp -a`` is a project of its own: ``motp-train resume=<run id>`` in the copy
continues the copy's checkpoint, MLflow run and artifacts and leaves the original byte for byte as it was;
the data hash names the data's content, not the folder it lies in."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, gt_detections, write_json, write_tiny_dataroot
from streammotp.data import DataConfig, load_frames
from streammotp.engine import checkpoint as ck
from streammotp.engine import mlflow_store as ms


def _tiny_run(data: Path) -> list[str]:
    """One optimizer step of a tiny model on the tiny dataroot ``data``."""
    return ["data=nuscenes", f"data.dataroot={data}", f"data.version={TINY_VERSION}", f"data.train_split={TINY_TRAIN}",
            f"data.val_split={TINY_VAL}", "data.future_len=2", "data.history_len=2",
            "detector=json", f"detector.path={data / 'gt.json'}", "model.dim=16", "model.heads=2", "model.num_layers=1",
            "model.pred_layers=1", "model.neighbours=4", "model.num_modes=3", "train.epochs=1",
            "train.steps_per_epoch=1", "train.batch_size=2", "train.val_max_windows=2", "train.progress=false",
            "train.threads=1", "train.online_eval=false", "logger.heartbeat_s=2"]


def _snapshot(root: Path) -> dict[str, tuple[bytes, int]]:
    """Every file and link under ``root``: its bytes (a link: its target) and modification time."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            if path.is_symlink():
                out[str(path.relative_to(root))] = (os.readlink(path).encode(), path.lstat().st_mtime_ns)
            elif path.is_file():
                out[str(path.relative_to(root))] = (path.read_bytes(), path.stat().st_mtime_ns)
    return out


@pytest.mark.slow
def test_a_copied_project_resumes_into_itself_and_leaves_the_original_untouched(tmp_path, in_process, mlflow_db_template):
    proj, proj2 = tmp_path / "proj", tmp_path / "proj2"
    data = write_tiny_dataroot(proj / "data" / "tiny")
    shutil.copy(mlflow_db_template, proj / "mlflow.db")
    write_json(data / "gt.json", gt_detections(data, TINY_VERSION))
    first = in_process([*_tiny_run(data), f"paths.root={proj}"])
    run_id, folder = first["run_id"], Path(first["run_dir"]).relative_to(proj)
    original = ms.connect(ms.resolve_store(proj)).get_run(run_id)
    assert original.data.tags[ms.TAG_CHECKPOINT] == folder.as_posix()  # recorded relative to the project

    shutil.copytree(proj, proj2, symlinks=True)  # cp -a
    before = _snapshot(proj)
    resumed = in_process([f"resume={run_id}", "train.epochs=2", f"paths.root={proj2}"])  # the copy is the project
    assert resumed["run_id"] == run_id and resumed["run_dir"] == str(proj2 / folder)

    state = ck.load(proj2 / folder / ck.LAST)  # the copy's own run folder, continued in place
    assert state["epoch"] == 2 and state["mlflow_run_id"] == run_id
    assert state["config"]["paths"]["root"] == str(proj2) and state["config"]["data"]["dataroot"] == str(proj2 / "data" / "tiny")
    assert list((proj2 / ".cache" / "frames").iterdir())  # the copy's data, cached in the copy
    run = ms.connect(ms.resolve_store(proj2)).get_run(run_id)
    assert run.info.status == "FINISHED" and any(k.startswith("streammotp.resume.") for k in run.data.tags)
    artifacts = Path(run.info.artifact_uri.removeprefix("file://"))
    assert artifacts.is_relative_to(proj2 / "mlartifacts")
    assert ck.load(artifacts / "checkpoints" / ck.LAST)["epoch"] == 2
    assert run.data.tags[ms.TAG_DATA_HASH] == original.data.tags[ms.TAG_DATA_HASH]  # same data in another folder
    after = _snapshot(proj)
    assert after.keys() == before.keys(), sorted(set(after) ^ set(before))
    assert [k for k in before if after[k] != before[k]] == []


def test_the_data_hash_of_two_copies_of_a_dataset_is_equal_and_follows_its_content(tmp_path):
    a = write_tiny_dataroot(tmp_path / "a")
    det = write_json(tmp_path / "det.json", gt_detections(a, TINY_VERSION))
    b = shutil.copytree(a, tmp_path / "elsewhere" / "b", copy_function=shutil.copyfile)  # new files, new mtimes
    for path in (b / TINY_VERSION).iterdir():
        os.utime(path, ns=(1_000_000_000, 1_000_000_000))
    c = shutil.copytree(a, tmp_path / "c")
    log = json.loads((c / TINY_VERSION / "log.json").read_text())
    log[0]["vehicle"] += "-other"
    (c / TINY_VERSION / "log.json").write_text(json.dumps(log))

    def store(root: Path):
        cfg = DataConfig(dataroot=str(root), version=TINY_VERSION, train_split=TINY_TRAIN, val_split=TINY_VAL)
        return load_frames(cfg, det, tmp_path / "cache")

    sa, sb, sc = store(a), store(b), store(c)
    assert sa.key != sb.key  # the cache entry is per folder (it records the dataroot it reads) ...
    assert sa.data_hash == sb.data_hash  # ... the data hash is not
    assert sc.data_hash != sa.data_hash
