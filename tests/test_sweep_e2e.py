"""A tiny sweep end to end into a real local MLflow store: killed after its first cell, re-run in
parallel (joblib, through the `mlflow server` the sweep command starts on 127.0.0.1), the finished
cell skipped, the table read back from MLflow (real processes, real training and evaluation)."""

import csv
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import psutil
import pytest

from streammotp.engine import mlflow_store as ms
from streammotp.experiments import tags

TINY = [
    "detector=gt", "eval.setting=multi_step", "train.epochs=1", "train.steps_per_epoch=2", "train.val_max_windows=1",
    "train.online_eval=false", "train.progress=false", "model.dim=16", "model.heads=2", "model.num_layers=1",
    "model.num_modes=2", "model.neighbours=8", "data.slice_len=2",
]


def _sweep_file(folder: Path, dataroot: Path, extra: tuple[str, ...] = ()) -> Path:
    spec = {
        "name": "tiny", "table": "test: memory bank on/off", "rows": ["model.memory_len"],
        "metrics": ["amota", "mota", "minade_k6_3s"], "grid": {"model.memory_len": [0, 2]},
        "overrides": [f"data.dataroot={dataroot}", *TINY, *extra],
        "scales": {"small": {"seeds": [0], "description": "smallest"}, "paper": {"seeds": [0, 1, 2]}},
        "plot": {"x": "model.memory_len", "y": ["amota"]},
    }
    path = folder / "tiny.yaml"
    path.write_text(json.dumps(spec))  # JSON is YAML
    return path


def _env(home: Path) -> dict:
    env = dict(os.environ, STREAMMOTP_HOME=str(home), OMP_NUM_THREADS="1", MLFLOW_DISABLE_TELEMETRY="true")
    env.pop("MLFLOW_TRACKING_URI", None)
    return env


def _cells(client, exp_id):
    return client.search_runs([exp_id], filter_string=f"tags.`{tags.TAG_KIND}` = '{tags.KIND_CELL}'")


@pytest.mark.slow
def test_tiny_sweep_killed_resumed_and_tabled(synth_dataroot, tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    sweep = [sys.executable, "-m", "streammotp.experiments.sweep", str(_sweep_file(tmp_path, synth_dataroot))]
    store = ms.resolve_store(home)
    client = ms.connect(store)  # create the store's schema before the sweep's processes open it
    proc = subprocess.Popen(sweep, env=_env(home), cwd=home, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    exp_id = None
    deadline = time.monotonic() + 240
    first = None
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
            if exp_id is None:
                exp = client.get_experiment_by_name("streammotp")
                exp_id = exp.experiment_id if exp else None
            if exp_id is not None:
                done = [r for r in _cells(client, exp_id) if r.info.status == "FINISHED"]
                if done:
                    first = done[0]
                    break
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:  # it ended on its own (a failure: reported below)
            pass
        out1 = proc.communicate(timeout=30)[0].decode()
    assert first is not None, f"no cell finished before the deadline:\n{out1[-4000:]}"
    cells = _cells(client, exp_id)
    assert sum(r.info.status == "FINISHED" for r in cells) == 1, out1[-3000:]
    parent_id = first.data.tags[tags.PARENT]
    assert client.get_run(parent_id).info.status == "RUNNING"  # killed: the sweep run was never ended

    proc2 = subprocess.run([*sweep, "hydra/launcher=parallel", "hydra.launcher.n_jobs=2"], env=_env(home), cwd=home,
                           capture_output=True, text=True, timeout=300)
    out2 = proc2.stdout + proc2.stderr
    assert proc2.returncode == 0, out2[-4000:]
    server = re.search(r"log through mlflow server (http://127\.0\.0\.1:(\d+))", out2)
    assert server, out2[-3000:]
    with pytest.raises(OSError):  # stopped with the sweep
        urllib.request.urlopen(server.group(1) + "/health", timeout=2)
    assert f"already finished in run {first.info.run_id}: skipped" in out2
    assert f"continuing sweep run {parent_id}" in out2
    cells = _cells(client, exp_id)
    assert sorted(r.data.params["model.memory_len"] for r in cells) == ["0", "2"]
    assert all(r.info.status == "FINISHED" and r.data.tags[tags.PARENT] == parent_id for r in cells)
    h = first.data.tags[tags.CELL_HASH]
    trains = client.search_runs([exp_id], filter_string=f"attributes.run_name LIKE 'cell-{h} %'")
    assert len(trains) == 2  # the finished cell was not trained again: its training and its eval run
    assert {r.info.run_name.split()[1] for r in trains} == {"train", "eval"}
    assert {r.data.tags[ms.TAG_DATASET] for r in trains} == {synth_dataroot.name}
    assert first.data.tags[ms.TAG_SPLIT] == "synth_val" and first.data.tags[ms.TAG_METHOD] == "streammotp"
    assert client.get_run(parent_id).info.status == "FINISHED"

    rc = subprocess.run([sys.executable, "-m", "streammotp.experiments.runs_cli", "--sweep", "tiny", "--format", "csv"],
                        env=_env(home), cwd=home, capture_output=True, text=True, timeout=120)
    assert rc.returncode == 0, rc.stderr
    rows = list(csv.DictReader(io.StringIO(rc.stdout)))
    assert [r["model.memory_len"] for r in rows] == ["0", "2"]
    for row in rows:
        cell = next(c for c in cells if c.data.params["model.memory_len"] == row["model.memory_len"])
        ev = client.get_run(cell.data.tags[tags.EVAL_RUN])  # the eval run motp-eval logged
        assert ev.data.tags[tags.TAG_TRAIN_RUN] == cell.data.tags[tags.TAG_TRAIN_RUN]
        for m in ("amota", "mota", "minade_k6_3s"):
            assert float(row[f"{m}_mean"]) == pytest.approx(ev.data.metrics[m], rel=1e-9)
        assert row["n_finished"] == "1" and row["n_not_finished"] == "0"
    ev_id = cells[0].data.tags[tags.EVAL_RUN]
    assert [a.path for a in client.list_artifacts(ev_id, "figures")], "the cell logs BEV figures on its eval run"
    viz = subprocess.run([sys.executable, "-m", "streammotp.viz.cli", "--run", ev_id, "--frames", "0,10",
                          "--out", str(tmp_path / "viz")], env=_env(home), cwd=home, capture_output=True, text=True,
                         timeout=120)
    assert viz.returncode == 0, viz.stderr
    assert len(list((tmp_path / "viz").glob("*.png"))) == 2
    sweep_dirs = list((home / "multirun" / "sweeps" / "tiny").iterdir())
    assert any((d / "table.md").exists() and (d / "tiny.png").exists() for d in sweep_dirs)


def _running(p: psutil.Process) -> bool:
    try:
        return p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


@pytest.mark.slow
def test_sigterm_stops_every_cell_of_a_parallel_sweep(synth_dataroot, tmp_path):
    """A stop sent to the sweep process alone (``kill PID``) reaches the cells in the launcher's pool workers,
    not only the multirun process: each checkpoints and ends KILLED and resumable, and no process of the
    sweep is left when it exits."""
    home = tmp_path / "home"
    home.mkdir()
    spec = _sweep_file(tmp_path, synth_dataroot, ("train.epochs=100000", "train.log_every=1"))
    sweep = [sys.executable, "-m", "streammotp.experiments.sweep", str(spec), "hydra/launcher=parallel",
             "hydra.launcher.n_jobs=2", "sweep.stop_timeout_s=120"]
    client = ms.connect(ms.resolve_store(home))
    proc = subprocess.Popen(sweep, env=_env(home), cwd=home, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    trains, deadline = [], time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None and len(trains) < 2:
            time.sleep(0.5)
            exp = client.get_experiment_by_name("streammotp")
            if exp is not None:  # both trainings are inside fit once they logged a step
                runs = client.search_runs([exp.experiment_id], filter_string="attributes.run_name LIKE 'cell-% train %'")
                trains = [r for r in runs if r.data.metrics]
        assert len(trains) == 2 and proc.poll() is None, f"the two cells did not both start training: {proc.poll()}"
        below = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGTERM)
        out = proc.communicate(timeout=150)[0].decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 1, out[-3000:]
    assert "still running after" not in out, out[-3000:]
    assert below and not [p for p in below if _running(p)], "processes of the stopped sweep are still running"
    for r in trains:
        run = client.get_run(r.info.run_id)
        assert run.info.status == "KILLED", out[-3000:]
        assert run.data.tags[ms.TAG_RESUMABLE] == "true" and run.data.tags[ms.TAG_END_REASON] == "signal:SIGTERM"
    cells = _cells(client, trains[0].info.experiment_id)
    assert len(cells) == 2 and all(c.info.status == "KILLED" for c in cells)
    assert client.get_run(cells[0].data.tags[tags.PARENT]).info.status == "KILLED"
