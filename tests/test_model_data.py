"""The model on the data package's window batches ``[B, k]`` of a dataroot (the real nuScenes-mini
keyframes and a synthetic twin, global coordinates in the hundreds to thousands of metres): finite losses
and gradients, pose invariance."""

import pytest
import torch

from conftest import REAL_VARIANT
from data_fixtures import mini_det, synth_cfg, synth_det  # noqa: F401
from model_fixtures import transform_window
from streammotp.data import DataConfig, load_frames, make_window_buffer
from streammotp.model import ModelConfig, build_model, rollout, window_loss

SMALL = dict(dim=32, heads=4, num_layers=1, pred_layers=1, num_modes=3)


@pytest.fixture(scope="module", params=[pytest.param("mini", marks=REAL_VARIANT, id="nuscenes-mini"),
                                        pytest.param("synth", id="synthetic")])
def batch(request):
    """Two windows of 3 frames of the validation split's perturbed GT detections."""
    root, det = request.getfixturevalue(f"{request.param}_dataroot"), request.getfixturevalue(f"{request.param}_det")
    if request.param == "mini":
        cfg = DataConfig(dataroot=str(root), version="v1.0-mini", train_split="mini_train", val_split="mini_val",
                         slice_len=3)
    else:
        cfg = synth_cfg(root, slice_len=3)
    store = load_frames(cfg, det, splits=[cfg.val_split])
    rb = make_window_buffer(store, list(range(len(store.scenes))), slice_len=3, batch_size=2, seed=0)
    return next(iter(rb))


def test_real_window_trains(batch):
    assert batch.batch_size == torch.Size([2, 3]) and batch.get(("det", "mask")).sum() > 10
    torch.manual_seed(0)
    model = build_model(ModelConfig(**SMALL, history_len=batch.get(("trk", "hist_xy")).shape[-2],
                                    future_len=batch.get(("trk", "gt_future")).shape[-2] - 1))
    losses, out = window_loss(model, batch, mem_keep_prob=0.5)
    assert all(torch.isfinite(v) for v in losses.values())
    assert losses["loss_pred"] > 0
    losses["loss"].backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert out.get(("out", "pred_det")).shape[:3] == (2, 3, batch.get(("det", "mask")).shape[-1])


def test_real_window_pose_invariance(batch):
    torch.manual_seed(0)
    model = build_model(ModelConfig(**SMALL, history_len=batch.get(("trk", "hist_xy")).shape[-2],
                                    future_len=batch.get(("trk", "gt_future")).shape[-2] - 1)).eval()
    moved = transform_window(batch.select("det", "trk", "ego", "timestamp", "is_init"), -0.7, (2500.0, -900.0))
    with torch.no_grad():
        a, b = rollout(model, batch), rollout(model, moved)
    for key in ("affinity", "log_plan", "pred_det", "pred_trk"):
        x, y = a.get(("out", key)), b.get(("out", key))
        f = torch.isfinite(x)
        assert (x[f] - y[f]).abs().max() < 1e-4, key
