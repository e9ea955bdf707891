"""motp-train end to end as real processes: MLflow logging, exact resume after SIGKILL, SIGTERM
checkpoint + resumable status, resume of the same MLflow run with continuous steps; a resume from a
lone file or an older file of a run starts a new run (folder and MLflow run); of two resumes of one run
only one runs."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.engine import checkpoint as ck

PAUSING_TRAIN = Path(__file__).with_name("pausing_train.py")

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("train_resume")]  # one worker builds the reference run

TINY_MODEL = ["model.dim=16", "model.heads=2", "model.num_layers=1", "model.pred_layers=1", "model.neighbours=4",
              "model.num_modes=3"]


def _overrides(root: Path, dataroot: Path, det: Path, name: str, epochs: int = 3) -> list[str]:
    return [
        "data=nuscenes", f"data.dataroot={dataroot}", f"data.version={TINY_VERSION}", f"data.train_split={TINY_TRAIN}",
        f"data.val_split={TINY_VAL}", "data.future_len=2", "data.history_len=2", "detector=json", f"detector.path={det}", *TINY_MODEL,
        f"train.epochs={epochs}", "train.batch_size=2", "train.progress=false", "train.threads=1",
        "train.lr_schedule.warmup_steps=2", "train.memory_sampling.start_epoch=1", "train.memory_sampling.ramp_epochs=2",
        "train.log_every=1", f"paths.root={root}", f"hydra.run.dir={root}/runs/{name}", f"logger.run_name={name}",
        "logger.heartbeat_s=2", "train.online_eval=false",
    ]


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.update(OMP_NUM_THREADS="1", MLFLOW_DISABLE_TELEMETRY="true", PYTHONUNBUFFERED="1", **extra)
    return env


def _train(args: list[str], **env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "streammotp.train", *args], capture_output=True, text=True,
                          env=_env(**env), timeout=240)


def _start_paused(args: list[str], epoch: int) -> subprocess.Popen:
    """motp-train that holds after epoch ``epoch``'s checkpoint until a signal (``pausing_train.py``)."""
    return subprocess.Popen([sys.executable, str(PAUSING_TRAIN), str(epoch), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=_env())


def _wait_for_epoch(run_dir: Path, epoch: int, proc: subprocess.Popen, timeout: float = 180) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"training exited early ({proc.returncode}):\n{proc.stdout.read()[-4000:]}")
        try:
            if ck.load(run_dir / ck.LAST)["epoch"] >= epoch:
                return
        except ck.CheckpointError:
            pass
        time.sleep(0.1)
    proc.kill()
    pytest.fail(f"no checkpoint of epoch {epoch} in {run_dir} within {timeout} s")


def _params(path: Path) -> dict[str, torch.Tensor]:
    return ck.load(path)["model"]


def _assert_same_params(a: Path, b: Path) -> None:
    pa, pb = _params(a), _params(b)
    assert pa.keys() == pb.keys()
    different = [k for k in pa if not torch.equal(pa[k], pb[k])]
    assert not different, f"parameters differ after resume: {different[:5]}"


@pytest.fixture(scope="module")
def root(tmp_path_factory, mlflow_db_template) -> Path:
    home = tmp_path_factory.mktemp("train_home")
    shutil.copy(mlflow_db_template, home / "mlflow.db")
    return home


@pytest.fixture(scope="module")
def reference(root, tiny_dataroot, tiny_gt_det) -> Path:  # noqa: F811
    """An uninterrupted 3-epoch run."""
    res = _train(_overrides(root, tiny_dataroot, tiny_gt_det, "ref"))
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-6000:]
    return root / "runs" / "ref"


def _client(root: Path):
    from streammotp.engine import mlflow_store as ms

    return ms.connect(ms.resolve_store(root))


def test_run_logs_params_tags_metrics_artifacts(reference, root):
    from streammotp.engine import mlflow_store as ms

    state = ck.load(reference / ck.LAST)
    assert state["epoch"] == 3 and (reference / ck.BEST).exists()
    client = _client(root)
    run = client.get_run(state["mlflow_run_id"])
    assert run.info.status == "FINISHED"
    params, tags, metrics = run.data.params, run.data.tags, run.data.metrics
    assert params["model.memory_len"] == "2" and params["detector"] == "json" and params["train.epochs"] == "3"
    assert params["data.slice_len"] == "3" and "resume" not in params
    for key in (ms.TAG_GIT_COMMIT, ms.TAG_GIT_DIRTY, ms.TAG_DATA_HASH, ms.TAG_DETECTION_HASH, ms.TAG_DETECTOR,
                ms.TAG_HOST, ms.TAG_HEARTBEAT, ms.TAG_PID):
        assert key in tags, key
    assert tags[ms.TAG_RESUMABLE] == "false" and tags[ms.TAG_END_REASON] == "finished"
    assert (tags[ms.TAG_METHOD], tags[ms.TAG_SPLIT], tags[ms.TAG_DETECTOR]) == ("streammotp", TINY_TRAIN, "json")
    assert ms.TAG_SETTING not in tags  # train.online_eval=false: no prediction metric, no prediction scope
    assert tags[ms.TAG_CHECKPOINT] == "runs/ref"  # relative to paths.root: a copied project finds its own
    for key in ("loss", "loss_track", "loss_pred", "val_loss", "assoc_acc", "mem_keep_prob", "lr"):
        assert key in metrics, key
    assert [m.step for m in client.get_metric_history(run.info.run_id, "loss")] == [1, 2, 3]
    keep = [m.value for m in client.get_metric_history(run.info.run_id, "mem_keep_prob")]
    assert keep[0] < keep[-1] == 1.0, keep  # the scheduled-sampling ramp
    arts = {a.path for a in client.list_artifacts(run.info.run_id, "checkpoints")}
    assert {"checkpoints/last.pt", "checkpoints/best.pt"} <= arts
    assert client.list_artifacts(run.info.run_id, "config")


def test_sigkill_after_epoch_1_then_resume_equals_uninterrupted(reference, root, tiny_dataroot, tiny_gt_det,  # noqa: F811
                                                                in_process):
    args = _overrides(root, tiny_dataroot, tiny_gt_det, "killed")
    run_dir = root / "runs" / "killed"
    proc = _start_paused(args, 1)
    _wait_for_epoch(run_dir, 1, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    killed = ck.load(run_dir / ck.LAST)
    assert killed["epoch"] == 1
    run_id = killed["mlflow_run_id"]
    assert _client(root).get_run(run_id).info.status == "RUNNING"  # a dead RUNNING run, told apart by its heartbeat
    # resume by MLflow run id; the config comes from the checkpoint
    out = in_process([f"resume={run_id}", f"paths.root={root}", "train.progress=false"])
    assert out["end_reason"] == "finished" and out["run_id"] == run_id and out["run_dir"] == str(run_dir)
    _assert_same_params(reference / ck.LAST, run_dir / ck.LAST)
    assert ck.load(run_dir / ck.LAST)["epoch"] == 3
    client = _client(root)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    assert [m.step for m in client.get_metric_history(run_id, "loss")] == [1, 2, 3]
    assert any(k.startswith("streammotp.resume.") for k in run.data.tags)


def test_sigterm_checkpoints_mid_epoch_and_resume_is_exact(reference, root, tiny_dataroot, tiny_gt_det,  # noqa: F811
                                                           in_process, capsys):
    from streammotp.engine import mlflow_store as ms

    args = _overrides(root, tiny_dataroot, tiny_gt_det, "term")
    run_dir = root / "runs" / "term"
    proc = _start_paused(args, 1)
    _wait_for_epoch(run_dir, 1, proc)
    proc.send_signal(signal.SIGTERM)
    out = proc.communicate(timeout=300)[0]
    assert proc.returncode == 128 + signal.SIGTERM, out[-4000:]
    state = ck.load(run_dir / ck.LAST)
    assert state["epoch"] == 1 and state["batch_in_epoch"] == 1, "the step in progress is finished, then checkpointed"
    client = _client(root)
    run = client.get_run(state["mlflow_run_id"])
    assert run.info.status == "KILLED"
    assert run.data.tags[ms.TAG_RESUMABLE] == "true" and run.data.tags[ms.TAG_END_REASON] == "signal:SIGTERM"
    # resume from the run folder with an edited (harmless) setting: recorded as a change tag
    out = in_process([f"resume={run_dir}", f"paths.root={root}", "train.log_every=2"])
    assert out["end_reason"] == "finished" and out["epoch"] == 3
    _assert_same_params(reference / ck.LAST, run_dir / ck.LAST)
    run = client.get_run(state["mlflow_run_id"])
    assert run.info.status == "FINISHED" and run.data.params["train.log_every"] == "1"
    change = [v for k, v in run.data.tags.items() if k.startswith("streammotp.resume.")]
    assert change and '"train.log_every": ["1", "2"]' in change[0]
    from streammotp.experiments import runs_cli

    assert runs_cli.main(["--root", str(root), "--where", "train.log_every=2", "--format", "csv"]) == 0
    listed = capsys.readouterr().out.strip().splitlines()
    assert len(listed) == 2 and listed[1].startswith(state["mlflow_run_id"]) and "train.log_every=2" in listed[1]


def test_fresh_run_into_a_taken_run_folder_is_refused(reference, root, tiny_dataroot, tiny_gt_det):  # noqa: F811
    """A second fresh run given the folder of an existing run (two runs started in the same instant,
    or a reused hydra.run.dir) stops before training and leaves that run's checkpoint untouched."""
    before = (reference / ck.LAST).read_bytes()
    args = [a for a in _overrides(root, tiny_dataroot, tiny_gt_det, "intruder") if not a.startswith("hydra.run.dir=")]
    res = _train([*args, f"hydra.run.dir={reference}"])
    assert res.returncode != 0
    out = res.stdout + res.stderr
    assert "already holds another training run" in out and str(reference) in out
    assert (reference / ck.LAST).read_bytes() == before


def _resumed_from(client, run_id: str) -> dict:
    from streammotp.engine import mlflow_store as ms

    return json.loads(client.get_run(run_id).data.tags[ms.TAG_RESUMED_FROM])


def _steps(client, run_id: str) -> list[int]:
    return [m.step for m in client.get_metric_history(run_id, "loss")]


def test_resume_from_a_lone_checkpoint_file_starts_a_new_run_under_the_root(reference, root, tmp_path, in_process):
    """``resume=/some/dir/model.pt``: that file, into a new run folder under paths.root and a new MLflow run."""
    lone = tmp_path / "elsewhere" / "model.pt"
    lone.parent.mkdir()
    shutil.copy(reference / ck.PREVIOUS, lone)  # the reference run after epoch 2
    before = (reference / ck.LAST).read_bytes()
    out = in_process([f"resume={lone}", f"paths.root={root}", "train.progress=false"])
    run_dir = Path(out["run_dir"])
    assert out["end_reason"] == "finished" and out["epoch"] == 3
    assert run_dir.is_relative_to(root / "runs") and run_dir != reference and sorted(os.listdir(lone.parent)) == ["model.pt"]
    _assert_same_params(reference / ck.LAST, run_dir / ck.LAST)  # continued exactly from that file's epoch 2
    client = _client(root)
    ref_id = ck.load(reference / ck.LAST)["mlflow_run_id"]
    assert out["run_id"] != ref_id
    assert _resumed_from(client, out["run_id"]) == {"checkpoint": str(lone.resolve()), "epoch": 2, "step": 4,
                                                    "run_id": ref_id}
    assert _steps(client, out["run_id"]) == [3] and _steps(client, ref_id) == [1, 2, 3]
    assert (reference / ck.LAST).read_bytes() == before


def test_resume_from_best_pt_older_than_last_pt_starts_a_new_run(reference, root, in_process):
    """``resume=<run>/best.pt`` resumes from best.pt; since the folder holds a newer last.pt, continuing there
    would overwrite later epochs and log their MLflow steps twice: a new run folder and MLflow run instead."""
    run = root / "runs" / "best-older"
    run.mkdir(parents=True)
    shutil.copy(reference / ck.LAST, run / ck.LAST)  # epoch 3: the folder's newest
    shutil.copy(reference / ck.PREVIOUS, run / ck.BEST)  # epoch 2
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    out = in_process([f"resume={run / ck.BEST}", f"paths.root={root}", "train.progress=false"])
    new = Path(out["run_dir"])
    assert new != run and new.is_relative_to(root / "runs") and out["epoch"] == 3
    _assert_same_params(reference / ck.LAST, new / ck.LAST)  # trained epoch 3 from best.pt's epoch 2
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    client = _client(root)
    assert _resumed_from(client, out["run_id"])["checkpoint"] == str(run / ck.BEST)
    assert _steps(client, out["run_id"]) == [3]


def test_a_second_resume_of_a_run_being_resumed_is_refused(reference, root, in_process):
    """Two resumes of one run folder: the one that claimed it runs; the other stops with an error naming the
    holder before it writes anything, and the claim is gone once the first has ended."""
    from streammotp.engine.rundir import MARKER, RunDirTaken

    run = root / "runs" / "twins"
    run.mkdir(parents=True)
    for name in (ck.LAST, ck.PREVIOUS):
        shutil.copy(reference / name, run / name)
    args = [f"resume={run}", f"paths.root={root}", "train.epochs=4", "logger.enabled=false", "train.progress=false"]
    first = _start_paused(args, 4)  # holds its claim after epoch 4's checkpoint
    try:
        _wait_for_epoch(run, 4, first)
        before = (run / ck.LAST).read_bytes()
        with pytest.raises(RunDirTaken, match=rf"{run} is being written by another training run \(pid {first.pid} "):
            in_process(args)
        assert (run / ck.LAST).read_bytes() == before
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=120)
        assert first.returncode in (0, 128 + signal.SIGTERM)  # its last epoch was done when it was stopped
    finally:
        if first.poll() is None:
            first.kill()
    state = ck.load(run / ck.LAST)
    assert state["epoch"] == 4 and state["step"] == 8 and not (run / MARKER).exists()
