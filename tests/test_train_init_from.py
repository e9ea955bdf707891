"""``train.init_from``: fine-tuning loads another checkpoint's model weights only, into a new MLflow run
(real local store); a different model config is refused naming the keys."""

import json
from pathlib import Path

import pytest
import torch

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.engine import checkpoint as ck

pytestmark = pytest.mark.slow  # two trainings, each opening a fresh MLflow sqlite store

TINY_MODEL = ["model.dim=16", "model.heads=2", "model.num_layers=1", "model.pred_layers=1", "model.neighbours=4",
              "model.num_modes=3", "model.free_modes=1"]


@pytest.fixture
def train(monkeypatch, tmp_path, tiny_dataroot, tiny_gt_det, in_process):  # noqa: F811
    """``motp-train`` composed and run in this process on the hand-made dataroot (1 epoch of 2 steps)."""
    monkeypatch.setenv("MLFLOW_DISABLE_TELEMETRY", "true")
    base = ["data=nuscenes", f"data.dataroot={tiny_dataroot}", f"data.version={TINY_VERSION}",
            f"data.train_split={TINY_TRAIN}", f"data.val_split={TINY_VAL}", "data.future_len=2", "data.history_len=2",
            "detector=json", f"detector.path={tiny_gt_det}", "train.epochs=1", "train.steps_per_epoch=2",
            "train.batch_size=2", "train.progress=false", "train.online_eval=false", "logger.log_checkpoints=false",
            "train.log_every=0",
            f"paths.root={tmp_path}"]
    return lambda name, extra: in_process([*base, *extra, f"logger.run_name={name}"])


def test_init_from_loads_weights_only_into_a_new_run_and_refuses_another_model(train, tmp_path):
    from streammotp.engine import mlflow_store as ms

    source = train("source", TINY_MODEL)
    src_state = ck.load(Path(source["run_dir"]) / ck.BEST)
    # lr 0: AdamW leaves the weights as loaded, so the new run's checkpoint holds exactly the source's weights
    tuned = train("tuned", [*TINY_MODEL, f"train.init_from={source['run_id']}", "train.lr=0.0"])
    state = ck.load(Path(tuned["run_dir"]) / ck.LAST)
    assert tuned["run_id"] != source["run_id"] and state["mlflow_run_id"] == tuned["run_id"]
    assert state["model"].keys() == src_state["model"].keys()
    assert all(torch.equal(state["model"][k], src_state["model"][k]) for k in state["model"])  # anchors included
    assert (state["epoch"], state["step"]) == (1, 2)  # its own count, not the source's continued
    steps = {int(s["step"]) for s in state["optimizer"]["state"].values()}
    assert steps == {2}  # a fresh optimizer: 2 steps, not 2 + the source's 2
    client = ms.connect(ms.resolve_store(tmp_path))
    run = client.get_run(tuned["run_id"])
    tag = json.loads(run.data.tags[ms.TAG_INIT_FROM])
    assert tag["run_id"] == source["run_id"] and tag["checkpoint"].endswith("best.pt") and tag["step"] == 2
    assert run.data.params["train.init_from"] == source["run_id"] and run.info.status == "FINISHED"
    assert [m.step for m in client.get_metric_history(source["run_id"], "loss")] == [1]  # the source run untouched
    path = Path(source["run_dir"]) / ck.BEST
    with pytest.raises(ck.CheckpointError, match=r"model.dim: checkpoint 16 != 24"):
        train("other", [*TINY_MODEL, "model.dim=24", f"train.init_from={path}", "logger=none"])
    with pytest.raises(ck.CheckpointError, match="does not exist"):
        train("missing", [*TINY_MODEL, f"train.init_from={tmp_path}/none.pt", "logger=none"])




def test_folds_learned_and_fine_tuned_rows(train, tmp_path, tiny_dataroot, tiny_gt_det):  # noqa: F811
    """experiments.folds with --ckpt (as trained) and --finetune (train.init_from per fold on its tuning scene)."""
    from streammotp.experiments import folds

    best = Path(train("source", [*TINY_MODEL, "logger=none"])["run_dir"]) / ck.BEST
    f = tmp_path / "splits.json"
    f.write_text(json.dumps({"both": ["scene-0001", "scene-0002"]}))
    out = tmp_path / "folds"
    rc = folds.main(["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", "both", "--splits-file",
                     str(f), "--detections", str(tiny_gt_det), "--out", str(out), "--grid", '{"min_hits": [1]}',
                     "--ckpt", str(best), "--finetune", str(best), "--finetune-epochs", "1",
                     "--eval-override", "eval.max_age=2", "--cache", str(tmp_path / "cache")])
    assert rc == 0
    result = json.loads((out / "folds.json").read_text())
    assert {"learned (best.pt)", "fine-tuned from best.pt"} <= set(result["summary"])
    for fold in result["folds"]:
        assert {e["max_age"] for e in fold["learned_eval"].values()} == {2}  # --eval-override on both rows
        tuned = ck.load(fold["finetune"]["checkpoint"])
        assert tuned["config"]["train"]["init_from"] == str(best)
        assert tuned["config"]["data"]["train_split"] == f"fold{fold['fold']}_tune"
