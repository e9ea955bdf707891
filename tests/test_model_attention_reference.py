"""The folded attention paths of ``MaskedAttention`` against a plain multi-head attention written out:
keys and values projected per key, the STPE term added to them, softmax over the valid keys."""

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
