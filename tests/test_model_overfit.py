"""A tiny model overfits one window: association accuracy >= 0.95 and best-mode ADE falls >= 5x."""

import pytest
import torch

from model_fixtures import make_window
from streammotp.model import ModelConfig, build_model, rollout, window_loss
from streammotp.model.geometry import global_to_agent
from streammotp.model.losses import gt_association


def _metrics(model, window):
    """(association accuracy over valid proposals, mean best-of-K ADE of proposals with a full future)."""
    model.eval()
    with torch.no_grad():
        out = rollout(model, window).flatten(0, 1)
    model.train()
    det_mask = out.get(("det", "mask"))
    a_g = gt_association(out.get(("trk", "id")), out.get(("trk", "mask")), out.get(("det", "gt_inst")), det_mask)
    pred_row = out.get(("out", "log_plan")).argmax(1)[:, :-1]
    acc = (pred_row == a_g.argmax(1)[:, :-1])[det_mask].float().mean().item()
    tf = model.cfg.future_len
    tgt = global_to_agent(out.get(("det", "gt_future"))[..., :tf, :], out.get(("det", "xyz"))[..., :2],
                          out.get(("det", "yaw"))).float()
    ade = (out.get(("out", "pred_det"))[..., :2] - tgt.unsqueeze(-3)).norm(dim=-1).mean(-1).min(-1).values
    full = out.get(("det", "gt_future_mask"))[..., :tf].all(-1) & det_mask
    return acc, ade[full].mean().item()


@pytest.mark.slow
def test_tiny_model_overfits_one_window():
    torch.manual_seed(0)
    window = make_window(batch=1, k=2, n_inst=6, n_slots=8, seed=2)
    # default losses (track_loss=nll, N_m = matched pairs); lambda raised because one window's summed
    # per-step GMM NLL is two orders larger than its tracking loss.
    cfg = ModelConfig(dim=32, heads=4, num_layers=1, pred_layers=1, num_modes=3, sinkhorn_iters=10,
                      track_loss_weight=100.0)
    model = build_model(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    acc0, ade0 = _metrics(model, window)
    assert acc0 < 0.8
    history = []
    for step in range(1, 301):
        losses, _ = window_loss(model, window)
        opt.zero_grad()
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
        if step % 25 == 0:
            acc, ade = _metrics(model, window)
            history.append((step, acc, ade))
            if acc >= 0.95 and ade <= ade0 / 5:
                break
    assert acc >= 0.95 and ade <= ade0 / 5, (acc0, ade0, history)
