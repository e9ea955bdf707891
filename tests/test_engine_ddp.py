"""DDP under torchrun with 2 real CPU processes (gloo): ranks stay identical, only rank 0 logs and
checkpoints, per-rank sampler state is saved, a resume continues with the same world size."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from data_fixtures import tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.engine import checkpoint as ck
from test_train_resume import _env, _overrides, in_process  # noqa: F401

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]


def _ddp(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(REPO / "launch" / "ddp.sh"), "2", *args], capture_output=True, text=True,
                          env=_env(PYTHON=sys.executable), timeout=300, cwd=REPO)


def test_ddp_two_ranks_identical_and_resume_keeps_world_size(tmp_path, tiny_dataroot, tiny_gt_det,  # noqa: F811
                                                             in_process):  # noqa: F811
    from streammotp.engine import mlflow_store as ms

    args = _overrides(tmp_path, tiny_dataroot, tiny_gt_det, "ddp", epochs=2) + ["train.batch_size=1"]
    res = _ddp(args)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-6000:]
    run_dir = tmp_path / "runs" / "ddp"
    state = ck.load(run_dir / ck.LAST)
    assert state["world_size"] == 2 and state["epoch"] == 2
    assert state["ddp_max_param_diff"] == 0.0, "ranks trained different parameters"
    ranks = state["sampler"]
    assert [r["rank"] for r in ranks] == [0, 1] and all(r["world_size"] == 2 for r in ranks)
    # 4 training windows, 2 ranks x batch 1 -> 2 steps per epoch on each rank
    assert state["step"] == 4
    client = ms.connect(ms.resolve_store(tmp_path))
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()],
                              filter_string="tags.`mlflow.runName` = 'ddp'")
    assert len(runs) == 1, "only rank 0 may create an MLflow run"
    assert runs[0].data.params["train.batch_size"] == "1"
    # one process cannot resume a 2-process run: its per-rank sampler state would not apply
    with pytest.raises(ck.CheckpointError, match="written by a run of 2 processes"):
        in_process([f"resume={run_dir}", f"paths.root={tmp_path}"])
    # the same world size resumes the same MLflow run, continuing the steps
    more = _ddp([f"resume={run_dir}", f"paths.root={tmp_path}", "train.epochs=3", "train.progress=false"])
    assert more.returncode == 0, more.stdout[-3000:] + more.stderr[-6000:]
    state = ck.load(run_dir / ck.LAST)
    assert state["epoch"] == 3 and state["step"] == 6 and state["ddp_max_param_diff"] == 0.0
    assert [m.step for m in client.get_metric_history(runs[0].info.run_id, "loss")] == [1, 2, 3]
    # the resumed launch pins its run folder under paths.root, not under the repository
    assert list((tmp_path / "runs").glob("*/ddp-*/train.log")), "launch/ddp.sh must honour paths.root"
