"""Every extension switch and every ablation row of Table II runs: two optimizer steps on real windows
of a synthetic dataroot, then two frames of the online tracker with that row's tracker knobs (the
full runs are bench/ and the sweeps' business)."""

from __future__ import annotations

import math

import pytest
import torch

from streammotp.data import load_frames
from streammotp.engine.objective import WindowObjective
from streammotp.model import build_model
from streammotp.tracking.config import EvalConfig
from streammotp.tracking.evaluate import make_model_tracker
from tracking_fixtures import TINY

FULL_EVAL = dict(gate_m={"car": 3.0, "truck": 3.5, "bus": 4.0, "trailer": 4.0, "motorcycle": 3.0, "bicycle": 2.5,
                         "pedestrian": 2.0}, max_age=6, output_coasted=True, track_score_hits=3.0, coast_history=False,
                 coast_min_step_m=0.3)
# (model overrides, tracklet mode, own-association probability, eval knobs)
ROWS = {
    "paper": ({}, "previous", 0.0, {}),
    "geo_affinity": ({"geo_affinity": True}, "previous", 0.0, {}),
    "motion_prior": ({"motion_prior": "cv"}, "previous", 0.0, {}),
    "prior_shrink": ({"motion_prior": "cv", "prior_shrink_mps": 0.5}, "previous", 0.0, {}),
    "vel_unknown": ({"vel_flag": True, "vel_dropout": 0.5}, "previous", 0.0, {}),
    "vel_unknown_window": ({"vel_flag": True, "vel_dropout": 0.5, "vel_dropout_unit": "window"}, "previous", 0.0, {}),
    "tracker_tracklets": ({}, "tracker", 0.0, {}),
    "own_assoc": ({}, "tracker", 1.0, {}),
    "management": ({}, "previous", 0.0, {**FULL_EVAL, "assignment": "hungarian", "min_hits": 2,
                                          "second_stage_score": 0.1, "birth_suppress_scale": 0.5}),
    "dual_tokens_step": ({"dual_tokens": "step"}, "previous", 0.0, {}),
    "infer_assoc_soft": ({"infer_assoc": "soft"}, "previous", 0.0, {}),
    "full": ({"geo_affinity": True, "motion_prior": "cv", "vel_flag": True, "vel_dropout": 0.2}, "tracker", 0.5,
             FULL_EVAL),
    # Table II's rows (memory bank, STPE, dual-stream predictor)
    "table2_none": ({"memory_len": 0, "stpe": False, "dual_stream": False}, "previous", 0.0, {}),
    "table2_no_memory": ({"memory_len": 0}, "previous", 0.0, {}),
    "table2_no_stpe": ({"stpe": False}, "previous", 0.0, {}),
    "table2_no_dual": ({"dual_stream": False}, "previous", 0.0, {}),
    "table2_full": ({"memory_len": 2, "stpe": True, "dual_stream": True}, "previous", 0.0, {}),
}


@pytest.fixture(scope="module")
def stores(synth_dataroot, tmp_path_factory):
    cache = tmp_path_factory.mktemp("smoke-cache")
    out = {}
    for mode in ("previous", "tracker"):
        out[mode] = load_frames({"dataroot": str(synth_dataroot), "version": "v1.0-trainval", "train_split": "synth_train",
                                 "val_split": "synth_val", "tracklets": {"mode": mode}},
                                synth_dataroot / "detections" / "centerpoint.json", cache, splits=["synth_train", "synth_val"])
    return out


@pytest.mark.parametrize("row", list(ROWS))
def test_two_steps_and_two_eval_frames(stores, row):
    model_kw, mode, own_prob, eval_kw = ROWS[row]
    store = stores[mode]
    torch.manual_seed(0)
    model = build_model({**TINY, **model_kw})
    objective = WindowObjective(model)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    s = store.scenes[store.split_scene_ids("synth_train")[0]]
    for step in range(2):
        window = torch.stack([store.frames[s.start + 5 * i + step: s.start + 5 * i + step + 3] for i in range(2)]).clone()
        window.set("is_init", torch.zeros(2, 3, 1, dtype=torch.bool))
        window["is_init"][:, 0] = True
        out = objective(window, 1.0, own_prob)
        assert math.isfinite(float(out["loss"].detach()))
        opt.zero_grad()
        out["loss"].backward()
        assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
        opt.step()
    tracker = make_model_tracker(model.eval(), store, EvalConfig(birth_score=0.1, **eval_kw))
    frames = store.scene_frames(store.split_scene_ids("synth_val")[0])
    with torch.no_grad():
        for t in range(2):
            boxes = tracker.step(frames[t])
    assert len(boxes) > 0 and len(set(boxes.track_id.tolist())) == len(boxes)
    assert boxes.modes.shape[1:] == (TINY["num_modes"], 12, 2) and torch.isfinite(torch.as_tensor(boxes.modes)).all()


@pytest.mark.parametrize("output_coasted", [True, False])
def test_coasted_boxes_are_reported_only_when_asked(stores, output_coasted):
    """``eval.output_coasted`` on the model's tracker: a frame whose detections all vanish leaves every
    track lost; on, each is reported at its coasted box (no detection slot, id kept); off, nothing is."""
    store = stores["previous"]
    torch.manual_seed(0)
    model = build_model(TINY).eval()
    tracker = make_model_tracker(model, store, EvalConfig(birth_score=0.1, max_age=3, output_coasted=output_coasted))
    frames = store.scene_frames(store.split_scene_ids("synth_val")[0])
    blind = frames[2].clone()
    blind.set(("det", "mask"), torch.zeros_like(blind.get(("det", "mask"))))
    with torch.no_grad():
        seen = [tracker.step(frames[t]) for t in range(2)]
        lost = tracker.step(blind)
    matched = set(seen[1].track_id[seen[1].slot >= 0].tolist())  # the tracks frame 1's detections kept alive
    assert matched
    if output_coasted:
        assert len(lost) > 0 and (lost.slot == -1).all()
        ids = set(lost.track_id.tolist())
        assert matched <= ids <= set(seen[0].track_id.tolist()) | set(seen[1].track_id.tolist())
        assert lost.modes.shape[1:] == (TINY["num_modes"], 12, 2) and torch.isfinite(torch.as_tensor(lost.modes)).all()
    else:
        assert all((b.slot >= 0).all() for b in seen) and len(lost) == 0
