"""Anchors (k-means + cache), losses (tracking with N_m = 0, wta vs mixture), agent/global conversion."""

import math

import torch

from streammotp.model import compute_anchors, load_or_compute_anchors
from streammotp.model.geometry import agent_to_global, global_to_agent
from streammotp.model.losses import gmm_nll, gt_association, prediction_loss, tracking_loss
from streammotp.model.mot_head import bound_uncertainty


def _blobs(seed=0):
    g = torch.Generator().manual_seed(seed)
    centres = torch.tensor([[30.0, 0.0], [20.0, 15.0], [0.0, 0.0]])
    return torch.cat([c + 0.5 * torch.randn(200, 2, generator=g) for c in centres]), centres


def test_kmeans_anchors_find_the_clusters_deterministically():
    pts, centres = _blobs()
    a = compute_anchors(pts, 3, seed=1)
    assert torch.equal(a, compute_anchors(pts, 3, seed=1))
    d = torch.cdist(centres, a).min(1).values
    assert (d < 0.2).all()


def test_anchor_cache_reuses_and_recomputes_on_new_key(tmp_path):
    pts, _ = _blobs()
    calls = []

    def fn():
        calls.append(1)
        return pts

    path = tmp_path / "anchors.pt"
    a = load_or_compute_anchors(path, {"data": "x"}, fn, 3, 0)
    b = load_or_compute_anchors(path, {"data": "x"}, fn, 3, 0)
    assert torch.equal(a, b) and len(calls) == 1
    load_or_compute_anchors(path, {"data": "y"}, fn, 3, 0)
    assert len(calls) == 2


def test_tracking_loss_guards_empty_frames_and_prefers_the_right_plan():
    trk_id = torch.tensor([[5, 6], [0, 0]])
    trk_mask = torch.tensor([[True, True], [False, False]])
    det_gt = torch.tensor([[6, 5, -1], [0, 0, 0]])
    det_mask = torch.tensor([[True, True, True], [False, False, False]])
    a_g = gt_association(trk_id, trk_mask, det_gt, det_mask)
    assert a_g[0].tolist() == [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0]] and a_g[1].sum() == 0
    good = torch.full((2, 3, 4), -9.0)
    good[0, 0, 1] = good[0, 1, 0] = good[0, 2, 2] = -0.01
    bad = torch.full((2, 3, 4), -0.5)
    u = torch.zeros(2, 3, 4, requires_grad=True)
    lg = tracking_loss(good, u, a_g)
    lb = tracking_loss(bad, u, a_g)
    assert lg[0] < lb[0] and lg[1] == 0 and lb[1] == 0
    lb.sum().backward()
    assert torch.isfinite(u.grad).all()
    # heteroscedastic form is bounded below in U for a fixed plan: its minimum over U is 1 + log(-A)
    us = torch.linspace(-5, 5, 201)
    vals = torch.stack([tracking_loss(bad, torch.full((2, 3, 4), float(x)), a_g)[0] for x in us])
    assert math.isclose(vals.min().item(), 1 + math.log(0.5), abs_tol=1e-3)


def test_uncertainty_floor_and_nll_form():
    raw = torch.linspace(-50, 50, 101)
    u = bound_uncertainty(raw, 0.0, 6.0)
    assert (u >= 0).all() and (u < 6.0).all() and (u.diff() >= 0).all() and u[-1] > 5.9
    sym = bound_uncertainty(raw, None, 6.0)
    assert sym.min() < -5.9 and sym.max() > 5.9
    # nll form: -sum(A_opt * A_g) / N_m, with N_m the real pairs ('matches') or every 1 of A_g ('all')
    a_g = gt_association(torch.tensor([[5, 6]]), torch.tensor([[True, True]]), torch.tensor([[6, 5, -1]]),
                         torch.tensor([[True, True, True]]))
    lp = -torch.arange(12, dtype=torch.float32).reshape(1, 3, 4) / 10
    picked = 0.1 + 0.4 + 1.0
    assert math.isclose(tracking_loss(lp, torch.zeros_like(lp), a_g, "matches", "nll").item(), picked / 2, rel_tol=1e-6)
    assert math.isclose(tracking_loss(lp, torch.zeros_like(lp), a_g, "all", "nll").item(), picked / 3, rel_tol=1e-6)


def test_wta_and_mixture_losses():
    t = 4
    target = torch.stack([torch.arange(1, t + 1, dtype=torch.float32), torch.zeros(t)], -1)[None, None]
    near = torch.cat([target[0, 0], torch.full((t, 2), -1.0), torch.zeros(t, 1)], -1)
    far = near.clone()
    far[:, 1] += 5.0
    gmm = torch.stack([far, near])[None, None]          # [1, 1, K=2, T, 5]
    prob = torch.tensor([[[0.7, 0.3]]])
    mask = torch.ones(1, 1, t, dtype=torch.bool)
    agent = torch.ones(1, 1, dtype=torch.bool)
    nll = (gmm_nll(gmm, target)).sum(-1)[0, 0]
    wta, n = prediction_loss(gmm, prob, target, mask, agent, "wta")
    assert n == 1 and torch.isclose(wta, nll[1] - math.log(0.3))
    mix, _ = prediction_loss(gmm, prob, target, mask, agent, "mixture")
    assert torch.isclose(mix, -torch.logsumexp(torch.log(prob[0, 0]) - nll, 0))
    # a masked future step is left out of the product over steps
    m2 = mask.clone()
    m2[..., -1] = False
    wta2, _ = prediction_loss(gmm, prob, target, m2, agent, "wta")
    assert torch.isclose(wta2, gmm_nll(gmm, target)[0, 0, 1, : t - 1].sum() - math.log(0.3))


def test_agent_global_round_trip_far_from_origin():
    g = torch.Generator().manual_seed(0)
    origin = torch.tensor([[8123.25, -4410.5]], dtype=torch.float64)
    yaw = torch.tensor([2.9], dtype=torch.float64)
    pts = origin[:, None] + torch.randn(1, 12, 2, generator=g, dtype=torch.float64) * 30
    local = global_to_agent(pts, origin, yaw)
    back = agent_to_global(local.float(), origin, yaw)
    assert (back - pts).abs().max() < 1e-5
    ahead = agent_to_global(torch.tensor([[[1.0, 0.0]]]), origin, yaw)
    torch.testing.assert_close(ahead[0, 0] - origin[0], torch.tensor([math.cos(2.9), math.sin(2.9)], dtype=torch.float64))


def _two_outcome_modes():
    """One context, two equally likely futures (straight, 2 m left or right at the end); modes: one
    near each future and one in the middle that is never the closest but never far."""
    t = 6
    x = torch.arange(1, t + 1, dtype=torch.float32)
    path = lambda side: torch.stack([x, side * 2.0 * x / t], -1)  # noqa: E731
    targets = torch.stack([path(1.0), path(-1.0)])[None]  # [1, A=2, T, 2]

    def mode(p):
        return torch.cat([p, torch.zeros(t, 3)], -1)

    modes = torch.stack([mode(path(1.15)), mode(path(-1.15)), mode(path(0.0))])  # [K=3, T, 5]
    return modes.expand(1, 2, 3, t, 5), targets


def _fitted_probabilities(target_temp):
    """The mode probabilities, shared by both agents (one context), that minimise the wta loss."""
    gmm, targets = _two_outcome_modes()
    logit = torch.zeros(3, requires_grad=True)
    opt = torch.optim.Adam([logit], lr=0.05)
    mask = torch.ones(1, 2, targets.shape[2], dtype=torch.bool)
    agent = torch.ones(1, 2, dtype=torch.bool)
    for _ in range(400):
        opt.zero_grad()
        loss, _ = prediction_loss(gmm, torch.softmax(logit, 0).expand(1, 2, 3), targets, mask, agent, "wta", target_temp)
        loss.backward()
        opt.step()
    return torch.softmax(logit, 0).detach()


def test_soft_mode_target_favours_the_mode_that_is_never_far():
    gmm, targets = _two_outcome_modes()
    mask = torch.ones(1, 2, targets.shape[2], dtype=torch.bool)
    agent = torch.ones(1, 2, dtype=torch.bool)
    prob = torch.softmax(torch.randn(1, 2, 3, generator=torch.Generator().manual_seed(1)), -1)
    hard, _ = prediction_loss(gmm, prob, targets, mask, agent, "wta")
    cold, _ = prediction_loss(gmm, prob, targets, mask, agent, "wta", 1e-4)
    assert torch.isclose(hard, cold)  # a vanishing temperature is the hard target
    p_hard = _fitted_probabilities(None)
    assert p_hard[2] < 0.01 and p_hard[:2].min() > 0.45  # the middle mode is never the closest
    p_soft = _fitted_probabilities(5.0)
    assert p_soft.argmax() == 2  # ... but it has the lowest expected error
