"""The model's extensions beyond the paper: the CV motion prior, "velocity unknown" inputs and the
geometric affinity term (each a switch; the paper's model is the default of ModelConfig)."""

from __future__ import annotations

import torch

from model_fixtures import make_window
from streammotp.model import ModelConfig, build_model, rollout
from streammotp.model.encoder import attribute_features
from streammotp.model.geometry import rotate
from streammotp.model.objects import read_objects


def _zero_residuals(model) -> None:
    """Every decoder head outputs zeros and the anchors are zero: the prior alone is left."""
    for pred in (model.core.det_pred, getattr(model.core, "trk_pred", None)):
        if pred is None:
            continue
        for layer in pred.layers:
            last = layer.head[-1]
            torch.nn.init.zeros_(last.weight)
            torch.nn.init.zeros_(last.bias)
    model.core.anchors.zero_()


def test_cv_prior_with_zero_residuals_is_a_pure_constant_velocity_prediction():
    window = make_window(batch=2, k=2, seed=5)
    torch.manual_seed(0)
    model = build_model(ModelConfig(dim=32, heads=4, num_layers=1, num_modes=3, motion_prior="cv")).eval()
    _zero_residuals(model)
    with torch.no_grad():
        out = rollout(model, window)
    frame = out[:, 1]
    det = read_objects(frame, "det")
    v = rotate(det.vel.double(), -det.yaw)  # the detector reports velocities here (vel_known absent = yes)
    steps = 0.5 * torch.arange(1, 13, dtype=torch.float64)
    want = (v[..., None, :] * steps[:, None]).float()  # [B, N, T, 2]
    mu = frame.get(("out", "pred_det"))[..., :2]  # [B, N, K, T, 2]
    m = det.mask
    assert (mu[m] - want[m][:, None]).abs().max() < 1e-4
    assert want[m].abs().max() > 1.0  # the window's objects move
    # with model.free_modes=1 only the first two modes ride on the prior; the third stays absolute
    torch.manual_seed(0)
    part = build_model(ModelConfig(dim=32, heads=4, num_layers=1, num_modes=3, motion_prior="cv", free_modes=1)).eval()
    _zero_residuals(part)
    with torch.no_grad():
        mu2 = rollout(part, window)[:, 1].get(("out", "pred_det"))[..., :2]
    assert (mu2[m][:, :2] - want[m][:, None]).abs().max() < 1e-4 and mu2[m][:, 2].abs().max() < 1e-6
    # the same model without the prior predicts the straight paths to its (zero) anchors: zeros
    model.cfg.__dict__["motion_prior"] = "none"
    with torch.no_grad():
        none = rollout(model, window)[:, 1].get(("out", "pred_det"))[..., :2]
    assert none[m].abs().max() < 1e-6


def test_shrunk_prior_stills_slow_agents_and_keeps_fast_ones():
    """``model.prior_shrink_mps``: the zero-residual prediction is the CV path of v |v|^2 / (|v|^2 + s^2)."""
    from streammotp.model.motion_prior import cv_path

    v = torch.tensor([[[0.25, 0.0], [0.0, 10.0]]], dtype=torch.float64)  # a parked car's noise, a fast car
    yaw = torch.zeros(1, 2, dtype=torch.float64)
    path = cv_path(v, yaw, 12, 0.5, shrink=0.5)[0, :, -1]  # endpoints at 6 s
    assert torch.allclose(path[0], torch.tensor([6 * 0.25 * 0.0625 / 0.3125, 0.0]).float())  # 1.5 m -> 0.3 m
    assert torch.allclose(path[1], torch.tensor([0.0, 60 * 100 / 100.25]).float())
    assert torch.equal(cv_path(v, yaw, 12, 0.5), cv_path(v, yaw, 12, 0.5, shrink=None))
    window = make_window(batch=2, k=2, seed=5)
    torch.manual_seed(0)
    model = build_model(ModelConfig(dim=32, heads=4, num_layers=1, num_modes=3, motion_prior="cv",
                                    prior_shrink_mps=1.0)).eval()
    _zero_residuals(model)
    with torch.no_grad():
        frame = rollout(model, window)[:, 1]
    det = read_objects(frame, "det")
    want = cv_path(det.vel.double(), det.yaw, 12, 0.5, shrink=1.0)  # [B, N, T, 2]
    mu = frame.get(("out", "pred_det"))[..., :2]
    m = det.mask
    assert (mu[m] - want[m][:, None]).abs().max() < 1e-4
    slow = m & (det.vel.norm(dim=-1) < 1.0)
    assert slow.any() and (want[slow][:, -1].norm(dim=-1) <= 0.5 * 6 * det.vel[slow].norm(dim=-1)).all()
    # the residual anchors are fitted over the same shrunk prior (the detector's velocities are known here)
    from streammotp.model.motion_prior import prior_endpoints

    frames = window[:, 1]
    plain, shrunk = prior_endpoints(frames, 12, 0.5), prior_endpoints(frames, 12, 0.5, shrink=1.0)
    speed2 = det.vel.double().square().sum(-1, keepdim=True)
    assert torch.allclose(shrunk[m], (plain.double() * speed2 / (speed2 + 1.0)).float()[m], atol=1e-5)


def test_prior_without_detector_velocity_comes_from_the_track():
    """With the association a tracked proposal's velocity is estimated from its track; a birth gets 0."""
    from streammotp.model.losses import gt_association
    from streammotp.model.motion_prior import proposal_velocity, tracklet_velocity

    frame = make_window(batch=2, k=2, seed=6)[:, 1]
    det, trk = read_objects(frame, "det"), read_objects(frame, "trk")
    unknown = torch.zeros(2, dtype=torch.bool)
    hist = [frame.get(("trk", k)) for k in ("hist_xy", "hist_t", "hist_mask")]
    trk_vel = tracklet_velocity(trk, unknown, hist[0], hist[1], hist[2])
    a = gt_association(frame.get(("trk", "id")), trk.mask, frame.get(("det", "gt_inst")), det.mask)[:, :-1, :-1]
    v = proposal_velocity(det, trk, a, unknown, trk_vel, 0.5)
    tracked = det.mask & (a.sum(1) > 0)
    born = det.mask & (a.sum(1) == 0)
    assert tracked.sum() > 5 and born.any()
    err = (v[tracked] - det.vel[tracked].double()).norm(dim=-1)  # the fixture's det/vel is near the truth
    assert err.median() < 0.5 and det.vel[tracked].norm(dim=-1).max() > 3.0
    assert (v[born] == 0).all()
    known = proposal_velocity(det, trk, a, torch.ones(2, dtype=torch.bool), trk_vel, 0.5)
    assert torch.equal(known[det.mask], det.vel.double()[det.mask])


def test_unknown_velocity_is_zeroed_and_flagged():
    window = make_window(batch=2, k=1, seed=2)
    frame = window[:, 0]
    det = read_objects(frame, "det")
    cfg = ModelConfig(dim=32, vel_flag=True)
    known = attribute_features(det, cfg, torch.tensor([True, True]))
    unknown = attribute_features(det, cfg, torch.tensor([True, False]))
    assert torch.equal(known[0], unknown[0])
    zero_vel = read_objects(frame, "det")
    zero_vel.vel = torch.zeros_like(zero_vel.vel)
    want = attribute_features(zero_vel, cfg, torch.tensor([True, True]))
    assert torch.equal(unknown[1][..., :-1], want[1][..., :-1])
    m = det.mask[1]
    assert (unknown[1][m, -1] == 0).all() and (known[1][m, -1] == 1).all()


def test_geometric_affinity_sees_the_distance_to_the_prediction():
    window = make_window(batch=1, k=2, seed=4)
    torch.manual_seed(0)
    model = build_model(ModelConfig(dim=32, heads=4, num_layers=1, num_modes=3, geo_affinity=True)).eval()
    with torch.no_grad():
        base = rollout(model, window)[:, 1].get(("out", "affinity"))
        moved = window.clone()
        xyz = moved.get(("det", "xyz")).clone()
        xyz[:, 1, 0, :2] += 5.0  # one proposal 5 m away: only its column of the pair term changes
        moved.set(("det", "xyz"), xyz)
        model.core.interaction.requires_grad_(False)
        geo_only = model.core.geo(read_objects(moved[:, 1], "trk"), read_objects(moved[:, 1], "det"),
                                  read_objects(moved[:, 1], "trk").xy)
        ref = model.core.geo(read_objects(window[:, 1], "trk"), read_objects(window[:, 1], "det"),
                             read_objects(window[:, 1], "trk").xy)
    changed = (geo_only - ref).abs() > 1e-7
    assert changed[..., 0].any() and not changed[..., 1:].any()
    assert torch.isfinite(base[torch.isfinite(base)]).all()


def test_own_association_rows_build_tracklets_from_the_previous_plan():
    """A row trained on its own association: its second frame's tracklets are its first frame's proposals
    under the ids its own plan gave (births new, matches inherited), labelled with their GT instance;
    the memory is written under those ids; rows that are not drawn keep the GT tracklets."""
    from streammotp.model.self_tracking import BIRTH_ID_BASE, own_ids

    window = make_window(batch=4, k=3, seed=8)
    torch.manual_seed(0)
    model = build_model(ModelConfig(dim=32, heads=4, num_layers=1, num_modes=3)).eval()
    with torch.no_grad():
        torch.manual_seed(1)
        gt = rollout(model, window, own_prob=0.0)
        torch.manual_seed(1)
        own = rollout(model, window, own_prob=1.0)
    first = own[:, 0]
    ids = own_ids(first, 0.3, 0)
    nxt = own[:, 1]
    m = nxt.get(("trk", "mask"))
    has = ids >= 0
    assert torch.equal(m & has, has)  # every proposal with a track is a tracklet in its own slot
    assert torch.equal(nxt.get(("trk", "id"))[has], ids[has])
    assert torch.equal(nxt.get(("trk", "gt_inst"))[has], first.get(("det", "gt_inst"))[has])
    assert torch.equal(nxt.get(("trk", "xyz"))[has], first.get(("det", "xyz"))[has])
    assert (ids[has] >= BIRTH_ID_BASE).any(), "an untrained model's plan leaves proposals unmatched: births"
    assert torch.equal(own[:, 0].get(("det", "id")), ids)  # the memory was written under own ids
    # the first frame is the cached one in both; later frames differ
    assert torch.equal(gt[:, 0].get(("trk", "mask")), own[:, 0].get(("trk", "mask")))
    assert not torch.equal(gt[:, 1].get(("trk", "id")), own[:, 1].get(("trk", "id")))


def test_window_velocity_dropout_drops_a_row_in_all_its_frames():
    """``vel_dropout_unit=window``: in training, a drawn row is velocity-less in every frame of its window (as a
    detector without velocities gives it), and the model sees exactly that: the same weights run with those
    rows' ``vel_known`` false and no dropout give the same outputs. Per-frame dropout leaves the frames alone."""
    window = make_window(batch=16, k=3, seed=3)
    kw = dict(dim=32, heads=4, num_layers=1, num_modes=3, vel_flag=True)
    torch.manual_seed(0)
    model = build_model(ModelConfig(**kw, vel_dropout=0.5, vel_dropout_unit="window")).train()
    plain = build_model(ModelConfig(**kw)).train()
    plain.load_state_dict(model.state_dict())
    with torch.no_grad():
        torch.manual_seed(4)
        out = rollout(model, window)
        known = out.get("vel_known")  # [B, k]
        assert known.shape == (16, 3)
        assert torch.equal(known, known[:, :1].expand_as(known))
        rows = known[:, 0]
        assert rows.any() and not rows.all()
        flagged = window.clone()
        flagged.set("vel_known", rows[:, None].expand(16, 3).clone())
        want = rollout(plain, flagged)
    assert torch.equal(out.get(("out", "pred_det")), want.get(("out", "pred_det")))
    assert torch.equal(out.get(("out", "log_plan")), want.get(("out", "log_plan")))
    per_frame = build_model(ModelConfig(**kw, vel_dropout=0.5)).train()
    with torch.no_grad():
        assert "vel_known" not in rollout(per_frame, window).keys()
