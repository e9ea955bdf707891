"""Streaming behaviour of the step: gradients through the window, padding, empty frames, step_mdp."""

import pytest
import torch
from torchrl.envs.utils import step_mdp

from model_fixtures import make_window, pad_window
from streammotp.model import ModelConfig, build_model, rollout, window_loss
from streammotp.model.losses import frame_losses
from streammotp.model.streaming import final_state

SMALL = dict(dim=32, heads=4, num_layers=1, pred_layers=1, num_modes=3)


@pytest.fixture(scope="module")
def window():
    return make_window(batch=2, k=3, seed=11)


@pytest.mark.parametrize("memory_len", [2, 0])
def test_loss_at_frame_3_reaches_inputs_of_frame_1(window, memory_len):
    torch.manual_seed(0)
    model = build_model(ModelConfig(**SMALL, memory_len=memory_len))
    w = window.clone()
    score = w.get(("det", "score")).clone().requires_grad_(True)
    w.set(("det", "score"), score)
    out = rollout(model, w)
    frame_losses(out[:, 2], model.cfg)["loss"].backward()
    g = score.grad
    if memory_len:
        assert g[:, 0].abs().sum() > 0          # through the memory bank
    else:
        assert g[:, 0].abs().sum() == 0         # no memory: frames are independent
    assert g[:, 2].abs().sum() > 0


def test_final_state_is_the_memory_rollout_carries(window):
    """A burn-in's state (``final_state`` over the first frames) continues a rollout exactly where the
    uninterrupted rollout over all frames would be: same outputs at the last frame."""
    torch.manual_seed(0)
    model = build_model(ModelConfig(**SMALL, memory_len=2)).eval()
    with torch.no_grad():
        whole = rollout(model, window)
        state = final_state(model, window[:, :2])
        rest = window[:, 2:].clone(recurse=False)
        rest.set("state", state.unsqueeze(1))
        cont = rollout(model, rest)
    assert state.get("mem_mask").any()  # the burn-in left something in the memory
    for key in (("out", "log_plan"), ("out", "pred_det"), ("out", "prob_det"), ("out", "pred_trk")):
        torch.testing.assert_close(cont.get(key)[:, 0], whole.get(key)[:, 2], rtol=0, atol=1e-6)


@pytest.mark.parametrize("training", [False, True])
def test_masked_padding_changes_no_output(window, training):
    torch.manual_seed(0)
    model = build_model(ModelConfig(**SMALL)).train(training)
    a = rollout(model, window)
    b = rollout(model, pad_window(window, extra=5))
    n, m = window.get(("det", "mask")).shape[-1], window.get(("trk", "mask")).shape[-1]
    per_object = {"pred_det": n, "prob_det": n, "feat_det": n, "pred_trk": m, "prob_trk": m}
    for key in ["affinity", "log_plan", "uncertainty", *per_object]:
        x, y = a.get(("out", key)), b.get(("out", key))
        if key == "affinity":
            y = y[..., :m, :n]
        elif key in per_object:
            y = y[:, :, : per_object[key]]
        else:   # [M+1, N+1]: drop the padded rows/columns, keep the bins
            y = torch.cat([y[..., :m, :], y[..., -1:, :]], -2)
            y = torch.cat([y[..., :n], y[..., -1:]], -1)
        assert torch.equal(torch.isfinite(x), torch.isfinite(y)), key
        f = torch.isfinite(x)
        torch.testing.assert_close(x[f], y[f], rtol=1e-5, atol=1e-5, msg=key)
    la, _ = window_loss(model, window)
    lb, _ = window_loss(model, pad_window(window, extra=5))
    torch.testing.assert_close(la["loss"], lb["loss"], atol=1e-4, rtol=1e-5)


def test_frames_without_proposals_or_tracklets(window):
    torch.manual_seed(0)
    model = build_model(ModelConfig(**SMALL))
    w = window.clone()
    dm = w.get(("det", "mask")).clone()
    tm = w.get(("trk", "mask")).clone()
    dm[0, 1] = False     # row 0, frame 1: no proposals
    tm[1, 0] = False     # row 1, frame 0: no tracklets
    dm[1, 2] = False
    tm[1, 2] = False     # row 1, frame 2: nothing at all
    w.set(("det", "mask"), dm)
    w.set(("trk", "mask"), tm)
    losses, out = window_loss(model, w)
    for v in losses.values():
        assert torch.isfinite(v)
    losses["loss"].backward()
    for name, p in model.named_parameters():
        assert p.grad is None or torch.isfinite(p.grad).all(), name
    plan = torch.exp(out.get(("out", "log_plan")))
    # with no proposals every tracklet dies (dustbin column); with no tracklets every proposal is born
    torch.testing.assert_close(plan[0, 1, :-1][tm[0, 1]][:, -1], torch.ones(int(tm[0, 1].sum())), atol=1e-4, rtol=0)
    torch.testing.assert_close(plan[1, 0, -1, :-1][dm[1, 0]], torch.ones(int(dm[1, 0].sum())), atol=1e-4, rtol=0)
    assert out.get(("out", "pred_det"))[0, 1].abs().sum() == 0


def test_step_output_moves_to_root_with_step_mdp(window):
    model = build_model(ModelConfig(**SMALL))
    td = window[:, 0].clone(recurse=False)
    td.set(("det", "id"), td.get(("det", "gt_inst")))
    td = model.step(td)
    nxt = step_mdp(td, keep_other=False)
    assert torch.equal(nxt.get(("state", "mem_id")), td.get(("next", "state", "mem_id")))
    frame = window[:, 1].clone(recurse=False)
    frame.update(nxt)
    frame.set(("det", "id"), frame.get(("det", "gt_inst")))
    model.step(frame)
    assert frame.get(("state", "mem_mask")).any()


def test_scheduled_sampling_masks_memory_in_training_only(window):
    torch.manual_seed(0)
    model = build_model(ModelConfig(**SMALL))
    full = rollout(model, window).get(("out", "feat_det"))
    none = rollout(model, window, mem_keep_prob=0.0).get(("out", "feat_det"))
    off = build_model(ModelConfig(**SMALL, memory_len=0))
    off.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("core.memory")}, strict=True)
    torch.testing.assert_close(none, rollout(off, window).get(("out", "feat_det")))
    assert (full[:, 1:] - none[:, 1:]).abs().max() > 1e-4
    model.eval()
    torch.testing.assert_close(rollout(model, window, mem_keep_prob=0.0).get(("out", "feat_det")),
                               rollout(model, window).get(("out", "feat_det")))
