"""The model switches that change what the step computes, not only which rows train: ``model.dual_stream``,
``model.dual_tokens``, ``model.infer_assoc``. One small random model on a synthetic window, each switch
against the default with the same weights where the weights can be shared."""

from __future__ import annotations

import pytest
import torch

from model_fixtures import make_window
from streammotp.model import ModelConfig, build_model, rollout
from streammotp.model.losses import frame_losses

SMALL = dict(dim=32, heads=4, num_layers=1, pred_layers=1, num_modes=3, memory_len=2)


@pytest.fixture(scope="module")
def window():
    return make_window(batch=2, k=3, seed=5)


def _model(**kw):
    torch.manual_seed(0)
    return build_model(ModelConfig(**SMALL, **kw))


def _loss_backward(model, window) -> dict[str, torch.Tensor]:
    out = rollout(model.train(), window)
    losses = [frame_losses(out[:, t], model.cfg) for t in range(out.batch_size[1])]
    loss = torch.stack([p["loss"] for p in losses]).mean()
    assert torch.isfinite(loss)
    loss.backward()
    return {n: p.grad for n, p in model.named_parameters()}


def test_single_stream_has_no_tracklet_branch(window):
    model = _model(dual_stream=False)
    assert not hasattr(model.core, "trk_pred") and not hasattr(model.core, "aux_tokens")
    with torch.no_grad():
        out = rollout(model.eval(), window)
    assert ("out", "pred_trk") not in out.keys(True) and ("out", "prob_trk") not in out.keys(True)
    n, k, tf = window.get(("det", "mask")).shape[-1], SMALL["num_modes"], model.cfg.future_len
    pred = out.get(("out", "pred_det"))
    assert pred.shape == (2, 3, n, k, tf, 5) and torch.isfinite(pred).all()
    grads = _loss_backward(model, window)
    assert all(torch.isfinite(g).all() for g in grads.values() if g is not None)
    det_pred = [g for name, g in grads.items() if name.startswith("core.det_pred.")]
    assert det_pred and all(g is not None for g in det_pred)  # the one predictor still trains, without aux tokens


def test_step_tokens_are_one_per_mode_and_step(window):
    model = _model(dual_tokens="step")
    shapes = []
    model.core.aux_tokens.register_forward_hook(lambda mod, args, res: shapes.append(tuple(res.shape)))
    with torch.no_grad():
        out = rollout(model.eval(), window)
    n, k, tf = window.get(("det", "mask")).shape[-1], SMALL["num_modes"], model.cfg.future_len
    # [B, valid proposals of the frame, K*Tf, D]: Eq. 8 as printed, one token per mode and step
    assert shapes and all(s[0] == 2 and s[1] <= n and s[2:] == (k * tf, SMALL["dim"]) for s in shapes)
    pred, prob = out.get(("out", "pred_det")), out.get(("out", "prob_det"))
    assert pred.shape == (2, 3, n, k, tf, 5) and torch.isfinite(pred).all()
    valid = window.get(("det", "mask"))
    torch.testing.assert_close(prob.sum(-1)[valid], torch.ones(int(valid.sum())))
    grads = _loss_backward(model, window)
    assert grads["core.aux_tokens.step_emb"] is not None and grads["core.aux_tokens.step_emb"].abs().sum() > 0


def test_soft_inference_association_changes_only_the_mapped_predictions(window):
    hard, soft = _model(infer_assoc="hard"), _model(infer_assoc="soft")
    soft.load_state_dict(hard.state_dict())
    with torch.no_grad():
        a, b = rollout(hard.eval(), window), rollout(soft.eval(), window)
        c = rollout(hard.train(), window)  # training always maps with the soft plan
    torch.testing.assert_close(a.get(("out", "log_plan")), b.get(("out", "log_plan")))
    torch.testing.assert_close(a.get(("out", "pred_trk")), b.get(("out", "pred_trk")))
    later = window.get(("det", "mask"))[:, 1:]  # frames with tracklets to map from
    da, db = a.get(("out", "pred_det"))[:, 1:][later], b.get(("out", "pred_det"))[:, 1:][later]
    assert torch.isfinite(db).all() and not torch.allclose(da, db)  # the hard argmax is not the soft plan
    torch.testing.assert_close(b.get(("out", "pred_det")), c.get(("out", "pred_det")))
