"""mlflow_store on a real local sqlite store and a real `mlflow server` on 127.0.0.1 (no mocks)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from streammotp.engine import mlflow_store as ms

MLFLOW = Path(sys.executable).parent / "mlflow"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def mlflow_server(tmp_path_factory):
    """A real tracking server owning its own sqlite file; yields its http URI."""
    root = tmp_path_factory.mktemp("mlflow_server")
    port = _free_port()
    env = dict(os.environ, MLFLOW_DISABLE_TELEMETRY="true")
    proc = subprocess.Popen(
        [str(MLFLOW), "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1",
         "--backend-store-uri", f"sqlite:///{root / 'mlflow.db'}", "--default-artifact-root", (root / "art").as_uri()],
        stdout=subprocess.DEVNULL, stderr=open(root / "server.log", "wb"), env=env, start_new_session=True)
    uri = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(uri + "/health", timeout=2) as r:
                if r.status == 200:
                    break
        except OSError:
            time.sleep(0.5)
        if proc.poll() is not None:
            pytest.fail(f"mlflow server exited: {(root / 'server.log').read_text()[-2000:]}")
    else:
        proc.kill()
        pytest.fail("mlflow server did not start within 90 s")
    yield uri
    os.killpg(proc.pid, 15)
    proc.wait(timeout=30)


def test_embedded_store_is_absolute_and_env_wins(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    store = ms.resolve_store(tmp_path)
    assert store.tracking_uri == f"sqlite:///{tmp_path.resolve() / 'mlflow.db'}"
    assert store.artifact_root == (tmp_path.resolve() / "mlartifacts").as_uri()
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5999")
    assert ms.resolve_store(tmp_path, "sqlite:////x/y.db").tracking_uri == "http://127.0.0.1:5999"


def test_unreachable_server_fails_fast_and_clearly():
    port = _free_port()
    t0 = time.monotonic()
    with pytest.raises(ms.TrackingUnreachable, match=rf"127\.0\.0\.1:{port} is unreachable"):
        ms.connect(ms.TrackingStore(f"http://127.0.0.1:{port}"), timeout_s=2)
    assert time.monotonic() - t0 < 10


def test_flatten_config_dotted_and_group_name():
    flat = ms.flatten_config({"model": {"memory_len": 2, "stpe": True}, "detector": {"name": "centerpoint", "path": None},
                              "train": {"betas": [0.9, 0.99]}, "hydra": {"x": 1}, "seed": 3})
    assert flat == {"model.memory_len": "2", "model.stpe": "True", "detector.name": "centerpoint", "detector.path": "None",
                    "detector": "centerpoint", "train.betas": "[0.9, 0.99]", "seed": "3"}


def _exercise(client, store, name):
    exp = ms.experiment_id(client, store, name)
    assert ms.experiment_id(client, store, name) == exp
    tags = ms.standard_tags(repo_dir=Path(__file__).parent, data_hash="d" * 8, detection_hash="e" * 8,
                            detector="gt", sweep="s1")
    run = ms.RunLogger(client, exp, run_name="t", tags=tags, heartbeat_s=0.5)
    run.log_params({"model.memory_len": 2, "seed": 0})
    run.log_metrics({"loss": 1.5, "amota": 0.25}, step=1)
    run.log_metrics({"loss": 1.0}, step=2)
    first = float(client.get_run(run.run_id).data.tags[ms.TAG_HEARTBEAT])
    time.sleep(1.6)
    second = float(client.get_run(run.run_id).data.tags[ms.TAG_HEARTBEAT])
    assert second > first, "heartbeat did not refresh"
    run.close("KILLED")
    got = client.get_run(run.run_id)
    assert got.info.status == "KILLED"
    assert got.data.params["model.memory_len"] == "2"
    assert got.data.metrics["loss"] == 1.0
    assert [m.step for m in client.get_metric_history(run.run_id, "loss")] == [1, 2]
    for key in (ms.TAG_GIT_COMMIT, ms.TAG_GIT_DIRTY, ms.TAG_HOST, ms.TAG_PID, ms.TAG_DATA_HASH,
                ms.TAG_DETECTION_HASH, ms.TAG_DETECTOR, ms.TAG_SWEEP):
        assert key in got.data.tags, key
    assert got.data.tags[ms.TAG_PID] == str(os.getpid())
    # the dead-run rule: KILLED is not "dead RUNNING"; a RUNNING run with an old beat is
    assert not ms.is_dead(got.info.status, got.data.tags)
    assert ms.is_dead("RUNNING", got.data.tags, now=second + ms.DEAD_AFTER_S + 1)
    # resume the same run: RUNNING again, steps continue
    again = ms.RunLogger(client, run_id=run.run_id, heartbeat_s=0.5)
    assert client.get_run(run.run_id).info.status == "RUNNING"
    again.log_metrics({"loss": 0.5}, step=3)
    again.close("FINISHED")
    assert [m.step for m in client.get_metric_history(run.run_id, "loss")] == [1, 2, 3]
    assert client.get_run(run.run_id).info.status == "FINISHED"


def test_local_store_run_roundtrip(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    store = ms.resolve_store(tmp_path)
    client = ms.connect(store)
    _exercise(client, store, "local")
    assert (tmp_path / "mlflow.db").exists()


@pytest.mark.slow  # a real tracking server process
def test_server_store_run_roundtrip(mlflow_server, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    store = ms.resolve_store(tmp_path)
    assert store.tracking_uri == mlflow_server and store.artifact_root is None
    client = ms.connect(store)
    _exercise(client, store, "server")
    assert not (tmp_path / "mlflow.db").exists()


_CONNECT_AT = """
import sys, time
from streammotp.engine import mlflow_store as ms
root, start = sys.argv[1], float(sys.argv[2])
time.sleep(max(0.0, start - time.time()))
store = ms.resolve_store(root)
ms.experiment_id(ms.connect(store), store, "race")
print("ok")
"""


@pytest.mark.slow  # four interpreters importing mlflow
def test_fresh_local_store_opened_by_processes_at_once(tmp_path):
    """Four real processes open a fresh sqlite store at the same instant (two trainings started
    together, a parallel sweep): schema creation is serialised, so every one of them succeeds."""
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env["MLFLOW_DISABLE_TELEMETRY"] = "true"
    start = time.time() + 8.0  # after every interpreter has imported mlflow
    procs = [subprocess.Popen([sys.executable, "-c", _CONNECT_AT, str(tmp_path), str(start)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(4)]
    results = [p.communicate(timeout=180) for p in procs]
    failed = [err[-1500:] for p, (out, err) in zip(procs, results) if p.returncode != 0 or "ok" not in out]
    assert not failed, failed[0]


def test_a_copied_store_logs_artifacts_into_its_own_folder(tmp_path, monkeypatch, mlflow_db_template):
    """``cp -a a b``: b's store points its experiments and runs at b/mlartifacts when opened; a's is untouched."""
    import shutil

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    shutil.copy(mlflow_db_template, a / "mlflow.db")
    store_a = ms.resolve_store(a)
    client_a = ms.connect(store_a)
    run = ms.RunLogger(client_a, ms.experiment_id(client_a, store_a, "copied"), heartbeat_s=5)
    run.log_text("x", "config/resolved.yaml")
    run.close()
    shutil.copytree(a, b, symlinks=True)
    before = (a / "mlflow.db").read_bytes()

    store_b = ms.resolve_store(b)
    client_b = ms.connect(store_b)
    assert client_b.get_experiment_by_name("copied").artifact_location == f"{store_b.artifact_root}/copied"
    again = ms.RunLogger(client_b, run_id=run.run_id, heartbeat_s=5)
    assert again.artifact_uri.startswith(store_b.artifact_root + "/copied/")
    again.log_text("y", "config/resolved.yaml")
    again.close()
    assert (Path(again.artifact_uri.removeprefix("file://")) / "config" / "resolved.yaml").read_text() == "y"
    assert (a / "mlflow.db").read_bytes() == before
    assert (Path(run.artifact_uri.removeprefix("file://")) / "config" / "resolved.yaml").read_text() == "x"
    assert ms.reroot_artifacts(b / "mlflow.db", store_b.artifact_root) == []  # once re-rooted, nothing to do
