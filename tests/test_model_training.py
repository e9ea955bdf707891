"""Regression for the dustbin collapse: a short training on windows of a synthesized scene (the
world's CenterPoint-like detections, mostly false positives) must learn the association, not send
every matched tracklet to its dustbin (what the symmetric-U heteroscedastic loss did)."""

import pytest
import torch

from streammotp.data import DataConfig, load_frames, make_window_buffer
from streammotp.engine.assoc_metrics import association_counts
from streammotp.model import ModelConfig, build_model, window_loss
from streammotp.model.losses import gt_association

TINY = dict(dim=32, heads=4, num_layers=1, pred_layers=1, num_modes=3, neighbours=8, sinkhorn_iters=10)


@pytest.fixture(scope="module")
def synth_windows(synth_dataroot):
    """Up to 8 batches of training windows ``[B=2, k=3]`` of the synthetic train scene (fixed order).
    Detections below score 0.3 are dropped (most false positives) so that each step is cheap."""
    cfg = DataConfig(dataroot=str(synth_dataroot), train_split="synth_train", val_split="synth_val", slice_len=3,
                     min_score=0.3)
    store = load_frames(cfg, synth_dataroot / "detections" / "centerpoint.json")
    buf = make_window_buffer(store, store.split_scene_ids("synth_train"), slice_len=3, batch_size=2, seed=0,
                             shuffle=False, stride=2)
    return [buf.sample() for _ in range(min(8, buf.sampler.batches_per_epoch(2)))]


def _association(model, windows):
    """(accuracy, accuracy of sending everything to the dustbins, mean plan mass of GT pairs)."""
    from streammotp.model import rollout

    model.eval()
    correct = total = base = 0.0
    mass = []
    with torch.no_grad():
        for w in windows:
            out = rollout(model, w).flatten(0, 1)
            tm, dm = out.get(("trk", "mask")).bool(), out.get(("det", "mask")).bool()
            ti, dg = out.get(("trk", "id")).long(), out.get(("det", "gt_inst")).long()
            c, t = association_counts(out.get(("out", "log_plan")), tm, dm, ti, dg)
            a_g = gt_association(ti, tm, dg, dm)
            correct, total = correct + float(c), total + float(t)
            base += float(a_g[:, :-1, -1].sum() + a_g[:, -1, :-1].sum())
            pairs = a_g[:, :-1, :-1] > 0
            mass.append(out.get(("out", "log_plan"))[:, :-1, :-1].exp()[pairs])
    model.train()
    return correct / total, base / total, torch.cat(mass).mean().item()


def train_briefly(cfg: ModelConfig, windows, steps: int = 200):
    """``steps`` AdamW steps cycling over ``windows``; returns (acc before, acc after, dustbin acc, pair mass)."""
    torch.manual_seed(0)
    model = build_model(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.01)
    acc0, dustbin_acc, _ = _association(model, windows)
    for step in range(steps):
        losses, _ = window_loss(model, windows[step % len(windows)], 1.0)
        opt.zero_grad()
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
    acc, _, pair_mass = _association(model, windows)
    return acc0, acc, dustbin_acc, pair_mass


@pytest.mark.slow
def test_short_training_learns_association_on_synthetic_windows(synth_windows):
    """Default loss settings. The symmetric-U heteroscedastic loss of before (uncertainty_floor=None,
    track_loss_norm=all, lambda 10, stpe_freqs=0) fails it: all plan mass goes to the dustbins. 200 steps, not
    fewer: at 120 the result sits on the threshold and flips between CPUs (float rounding of AVX2 vs AVX-512)."""
    acc0, acc, dustbin_acc, pair_mass = train_briefly(ModelConfig(**TINY), synth_windows)
    assert pair_mass > 0.3, (acc0, acc, dustbin_acc, pair_mass)
    assert acc >= dustbin_acc + 0.6 * (1.0 - dustbin_acc), (acc0, acc, dustbin_acc, pair_mass)
