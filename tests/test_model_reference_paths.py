"""Optimised model paths against plain references written out: ``MaskedAttention``'s folded paths
against a multi-head attention that projects every key and adds the STPE term to it; the dual stream's
``map_tracklet_predictions`` against a loop over tracklets and proposals."""

import math

import pytest
import torch

from streammotp.model.layers import MaskedAttention


def plain_attention(att: MaskedAttention, q, x, valid, rel=None, rel_weight=None):
    """``q [B, G, D]``, ``x [B, S, D]``, ``valid [B, S]``, ``rel [B, S, R]``, ``rel_weight [2D, R]``."""
    h = att.heads
    b, g, d = q.shape
    c = d // h
    kv = att.kv(x)
    if rel is not None:
        kv = kv + rel @ rel_weight.T
    k, v = kv[..., :d], kv[..., d:]
    qh = att.q(q).view(b, g, h, c).transpose(1, 2)                # [B, h, G, c]
    kh, vh = (t.view(b, -1, h, c).transpose(1, 2) for t in (k, v))  # [B, h, S, c]
    scores = qh @ kh.transpose(-1, -2) / math.sqrt(c)
    scores = scores.masked_fill(~valid[:, None, None, :], -math.inf)
    w = torch.softmax(scores, -1).nan_to_num(0.0)
    out = att.out((w @ vh).transpose(1, 2).reshape(b, g, d))
    return out * valid.any(-1)[:, None, None]


@pytest.mark.parametrize("g", [1, 3])
@pytest.mark.parametrize("with_rel", [False, True])
def test_folded_attention_equals_the_plain_one(g, with_rel):
    torch.manual_seed(0)
    b, s, d, heads, r = 4, 7, 16, 4, 5
    att = MaskedAttention(d, heads)
    q, x = torch.randn(b, g, d), torch.randn(b, s, d)
    valid = torch.rand(b, s) > 0.4
    valid[0] = False   # an item without any valid key: zero output
    valid[1, 0] = True
    rel, rel_weight = (torch.randn(b, s, r), torch.randn(2 * d, r)) if with_rel else (None, None)
    ref = plain_attention(att, q, x, valid, rel, rel_weight)
    proj = att.attend_projected(q, att.kv(x), valid, rel, rel_weight)
    torch.testing.assert_close(proj, ref, rtol=1e-5, atol=1e-5)
    gathered = att.attend_gathered(q, x, valid, rel, rel_weight)
    torch.testing.assert_close(gathered, ref, rtol=1e-5, atol=1e-5)
    assert ref[0].abs().max() == 0 and proj[0].abs().max() == 0 and gathered[0].abs().max() == 0


def test_shared_queries_are_projected_once_and_broadcast():
    torch.manual_seed(1)
    b, s, d = 3, 6, 8
    att = MaskedAttention(d, 2)
    q, x = torch.randn(2, d), torch.randn(b, s, d)
    valid = torch.ones(b, s, dtype=torch.bool)
    ref = plain_attention(att, q.expand(b, 2, d), x, valid)
    torch.testing.assert_close(att.attend_projected(q, att.kv(x), valid), ref, rtol=1e-5, atol=1e-5)


def test_tracklet_predictions_mapped_to_proposals_equal_an_explicit_loop():
    """``map_tracklet_predictions`` (one float64 einsum about the ego) against the sum over tracklets of
    each mode path taken to global coordinates and back into the proposal's frame, far from the origin."""
    from types import SimpleNamespace

    from streammotp.model.geometry import agent_to_global, global_to_agent
    from streammotp.model.model import map_tracklet_predictions

    g = torch.Generator().manual_seed(2)
    b, m, n, k, t = 2, 4, 3, 2, 5
    f64 = torch.float64
    trk = SimpleNamespace(xy=torch.rand(b, m, 2, generator=g, dtype=f64) * 60 + 4000.0,
                          yaw=torch.rand(b, m, generator=g, dtype=f64) * 6.3 - 3.15)
    det = SimpleNamespace(xy=torch.rand(b, n, 2, generator=g, dtype=f64) * 60 + 4000.0,
                          yaw=torch.rand(b, n, generator=g, dtype=f64) * 6.3 - 3.15)
    mu = torch.randn(b, m, k, t, 2, generator=g) * 10
    assoc = torch.rand(b, m, n, generator=g) * (torch.rand(b, m, n, generator=g) > 0.3)
    centre = torch.tensor([[4010.0, 4020.0], [4030.0, 4000.0]], dtype=f64)
    mapped, mass = map_tracklet_predictions(mu, trk, det, assoc, centre)
    for bi in range(b):
        for j in range(n):
            ref = torch.zeros(k, t, 2, dtype=f64)
            for i in range(m):
                world = agent_to_global(mu[bi, i], trk.xy[bi, i].expand(k, 2), trk.yaw[bi, i].expand(k))
                ref += assoc[bi, i, j].double() * global_to_agent(world, det.xy[bi, j].expand(k, 2), det.yaw[bi, j].expand(k))
            torch.testing.assert_close(mapped[bi, j].double(), ref, rtol=1e-5, atol=1e-4)
            torch.testing.assert_close(mass[bi, j], assoc[bi, :, j].sum(), rtol=1e-6, atol=1e-6)
