"""Log-domain Sinkhorn with dustbins: marginals, dustbin absorption, empty sides."""

import torch

from streammotp.model.mot_head import hard_association, log_sinkhorn


def _plan(scores, rows, cols, iters=200):
    return torch.exp(log_sinkhorn(scores, rows, cols, iters))


def test_marginals_are_met_with_padding():
    torch.manual_seed(0)
    b, m, n = 3, 5, 7
    scores = torch.randn(b, m + 1, n + 1) * 3
    rows = torch.tensor([[1, 1, 1, 1, 1], [1, 1, 0, 1, 0], [1, 0, 0, 0, 0]], dtype=torch.bool)
    cols = torch.tensor([[1] * 7, [1, 0, 1, 1, 0, 0, 1], [0, 0, 1, 0, 0, 0, 0]], dtype=torch.bool)
    p = _plan(scores, rows, cols)
    for i in range(b):
        mb, nb = int(rows[i].sum()), int(cols[i].sum())
        r, c = p[i].sum(1), p[i].sum(0)
        torch.testing.assert_close(r[:m][rows[i]], torch.ones(mb), atol=1e-4, rtol=0)
        torch.testing.assert_close(c[:n][cols[i]], torch.ones(nb), atol=1e-4, rtol=0)
        torch.testing.assert_close(r[m], torch.tensor(float(nb)), atol=1e-3, rtol=0)
        torch.testing.assert_close(c[n], torch.tensor(float(mb)), atol=1e-3, rtol=0)
        assert p[i, :m][~rows[i]].sum() == 0 and p[i, :, :n][:, ~cols[i]].sum() == 0


def test_dustbins_absorb_unmatched_objects():
    # tracklets 0,1 match proposals 1,0; tracklet 2 has no partner; proposal 2 is new
    m, n = 3, 3
    s = torch.full((1, m + 1, n + 1), -5.0)
    s[0, 0, 1] = s[0, 1, 0] = 8.0
    s[0, :, n] = 0.0
    s[0, m, :] = 0.0
    p = _plan(s, torch.ones(1, m, dtype=torch.bool), torch.ones(1, n, dtype=torch.bool))[0]
    assert p[0, 1] > 0.9 and p[1, 0] > 0.9
    assert p[2, n] > 0.9          # dead tracklet -> dustbin column
    assert p[m, 2] > 0.9          # new proposal -> dustbin row
    a = hard_association(torch.log(p).unsqueeze(0))[0]
    assert a.tolist() == [[0, 1, 0], [1, 0, 0], [0, 0, 0]]


def test_more_tracklets_than_proposals_send_the_rest_to_the_bin():
    m, n = 4, 1
    s = torch.zeros(1, m + 1, n + 1)
    s[0, 2, 0] = 6.0
    p = _plan(s, torch.ones(1, m, dtype=torch.bool), torch.ones(1, n, dtype=torch.bool))[0]
    assert p[2, 0] > 0.9
    torch.testing.assert_close(p[[0, 1, 3], n], torch.ones(3), atol=0.1, rtol=0)


def test_empty_sides_give_finite_plans_and_gradients():
    scores = torch.randn(2, 4, 5, requires_grad=True)
    rows = torch.tensor([[0, 0, 0], [1, 1, 0]], dtype=torch.bool)
    cols = torch.tensor([[1, 1, 0, 0], [0, 0, 0, 0]], dtype=torch.bool)
    lp = log_sinkhorn(scores, rows, cols, 50)
    p = torch.exp(lp)
    torch.testing.assert_close(p[0, 3, :2], torch.ones(2), atol=1e-4, rtol=0)   # no tracklets: births
    torch.testing.assert_close(p[1, :2, 4], torch.ones(2), atol=1e-4, rtol=0)   # no proposals: deaths
    torch.where(torch.isfinite(lp), lp, torch.zeros_like(lp)).sum().backward()
    assert torch.isfinite(scores.grad).all()


def test_floored_exponentials_match_the_plain_reductions():
    """Sinkhorn's logsumexp and the attention softmax floor ``x - max`` before exp (speed): the
    results must equal torch's own reductions, masked entries and far tails included."""
    from streammotp.model.layers import masked_softmax
    from streammotp.model.mot_head import _logsumexp

    g = torch.Generator().manual_seed(0)
    x = torch.rand(3, 9, 11, generator=g) * -300.0
    x[:, :, 0] = torch.randn(3, 9, generator=g)
    x[0, 2, 3:] = -1e9
    torch.testing.assert_close(_logsumexp(x, 2), torch.logsumexp(x.double(), 2).float(), rtol=0, atol=1e-6)
    torch.testing.assert_close(_logsumexp(x, 1), torch.logsumexp(x.double(), 1).float(), rtol=0, atol=1e-6)
    valid = torch.rand(3, 9, 11, generator=g) > 0.3
    valid[1, 4] = False
    ref = torch.softmax(x.double().masked_fill(~valid, -torch.inf), -1).nan_to_num(0.0).float()
    torch.testing.assert_close(masked_softmax(x, valid), ref, rtol=0, atol=1e-6)
