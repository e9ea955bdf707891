"""The paper's Setting 1 (one-step MOTP): GT detections and GT past; futures of the prediction
challenge's agents only, in a file the devkit's prediction-challenge loader takes; a track keeps one
id across frames."""

from __future__ import annotations

import json
from collections import defaultdict

import torch

from streammotp.model import build_model
from streammotp.tracking.config import EvalConfig
from streammotp.tracking.evaluate import evaluate_tracker, make_model_tracker
from tracking_fixtures import TINY, synth_store


def test_setting1_files_pass_the_devkit_challenge_loader_and_ids_hold(synth_dataroot, tmp_path):
    from nuscenes.eval.prediction.data_classes import Prediction
    from nuscenes.eval.prediction.splits import get_prediction_challenge_split

    store = synth_store(synth_dataroot, "gt", cache=tmp_path / "cache", splits=("synth_val",))
    torch.manual_seed(0)
    model = build_model(TINY).eval()
    # match_prob=0: the untrained model's every greedy pair is taken, wrong ones included; a birth on an
    # instance whose index a wrongly matched track holds must not reuse it (the scorer refuses repeated ids)
    loose = EvalConfig(setting="one_step", birth_score=0.1, match_prob=0.0, output_coasted=True, max_age=3,
                       export_devkit=False, figures={"frames_per_scene": 0})
    assert evaluate_tracker(make_model_tracker(model, store, loose), store, "synth_val", loose, tmp_path / "loose")[0]["amota"] >= 0
    cfg = EvalConfig(setting="one_step", birth_score=0.1, figures={"frames_per_scene": 0})
    metrics, files = evaluate_tracker(make_model_tracker(model, store, cfg), store, "synth_val", cfg, tmp_path / "out")
    assert metrics["pred_agents"] > 0 and metrics["pred_pairs_3s"] > 0

    entries = json.loads(files["predictions_devkit"].read_text())
    challenge = set(get_prediction_challenge_split("val", dataroot=str(synth_dataroot)))
    assert entries and len(entries) == metrics["pred_pairs_3s"]
    for e in entries:
        p = Prediction.deserialize(e)  # the devkit's own loader of challenge entries
        assert p.prediction.shape == (TINY["num_modes"], 6, 2) and len(p.probabilities) == TINY["num_modes"]
        assert f"{p.instance}_{p.sample}" in challenge

    # every GT instance (detector=gt: each box is one) is tracked under one id through the scene
    tracked = json.loads(files["tracking"].read_text())["results"]
    frames = store.scene_frames(store.split_scene_ids("synth_val")[0])
    tokens = store.sample_tokens(store.split_scene_ids("synth_val")[0])
    ids_of = defaultdict(set)
    for t, token in enumerate(tokens):
        by_xy = {tuple(round(v, 2) for v in b["translation"][:2]): b["tracking_id"] for b in tracked[token]}
        det = frames[t]["det"]
        for j in torch.nonzero(det["mask"]).flatten().tolist():
            key = tuple(round(float(v), 2) for v in det["xyz"][j, :2])
            if key in by_xy:
                ids_of[int(det["gt_inst"][j])].add(by_xy[key])
    assert len(ids_of) > 10
    assert all(len(v) == 1 for v in ids_of.values())
