"""``motp-data detect``: a profile applied to any dataroot's GT, by the code ``motp-data synth`` uses;
devkit-loadable output; the points-unknown mode."""

import json
from pathlib import Path

import numpy as np
import pytest

from streammotp.data.cli import main as motp_data
from streammotp.data.detections import read_detections
from streammotp.data.tables import read_dataroot
from streammotp.world import compare
from streammotp.world.detect import load_profile, read_frames, resolve_points

from data_fixtures import copy_dataroot, tiny_dataroot  # noqa: F401

VERSION = "v1.0-trainval"


def _figures(dataroot: Path, path: Path) -> dict[str, float]:
    root = read_dataroot(dataroot, VERSION)
    tokens = [t for s in root.scenes for t in s.sample_tokens]
    dets, _ = read_detections(path, tokens)
    m = compare.match(root, dets, tokens)
    a = m.arrays()
    return {"recall": float(a["gt_hit"].mean()), "fp_per_sample": len(a["fp_score"]) / m.samples,
            "tp": len(a["tp_score"]), "fp": len(a["fp_score"])}


def test_detect_writes_a_file_the_devkit_loads(synth_dataroot: Path, tmp_path: Path, capsys):
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.common.loaders import load_prediction
    from nuscenes.eval.detection.data_classes import DetectionBox

    out = tmp_path / "megvii.json"
    args = [f"dataroot={synth_dataroot}", f"version={VERSION}", "profile=megvii", "seed=1", f"out={out}"]
    assert motp_data(["detect", *args]) == 0
    assert "lidar point counts known" in capsys.readouterr().out
    config_factory("detection_cvpr_2019")
    boxes, meta = load_prediction(str(out), 500, DetectionBox)
    samples = json.loads((synth_dataroot / VERSION / "sample.json").read_text())
    assert set(boxes.sample_tokens) == {s["token"] for s in samples}
    assert meta["use_lidar"] is True and len(boxes.all) > 20 * len(samples)
    assert min(b.detection_score for b in boxes.all) >= 0.1  # the profile's score cut


def test_detect_refuses_to_overwrite(tiny_dataroot: Path, tmp_path: Path, capsys):  # noqa: F811
    out = tmp_path / "d.json"
    args = ["detect", f"dataroot={tiny_dataroot}", f"version={VERSION}", "profile=centerpoint", f"out={out}"]
    assert motp_data(args) == 0
    assert "lidar point counts unknown" in capsys.readouterr().out  # the tiny tables have 5 points on every box
    before = out.read_bytes()
    assert motp_data([*args, "seed=3"]) == 2
    assert "force=true" in capsys.readouterr().err and out.read_bytes() == before
    assert motp_data([*args, "seed=3", "force=true"]) == 0
    assert out.read_bytes() != before


@pytest.mark.parametrize("profile", ["centerpoint", "megvii"])
def test_detect_on_a_synthetic_dataroot_equals_synthesis(synth_dataroot: Path, tmp_path: Path, profile: str):
    """Another seed: the same recall and FP rate as synthesis's own file within sampling noise (2 scenes:
    ~1.6k GT boxes, ~2.5k false positives); synthesis's seed (megvii): the same boxes."""
    own = _figures(synth_dataroot, synth_dataroot / "detections" / f"{profile}.json")
    runs = ((1, 0.04, 0.10), (0, 0.0, 0.0)) if profile == "megvii" else ((1, 0.04, 0.10),)
    for seed, tol_recall, tol_fp in runs:
        out = tmp_path / f"{profile}-{seed}.json"
        assert motp_data(["detect", f"dataroot={synth_dataroot}", f"version={VERSION}", f"profile={profile}",
                          f"seed={seed}", f"out={out}"]) == 0
        ours = _figures(synth_dataroot, out)
        assert abs(ours["recall"] - own["recall"]) <= tol_recall, (seed, ours, own)
        assert abs(ours["fp_per_sample"] - own["fp_per_sample"]) <= tol_fp * own["fp_per_sample"], (seed, ours, own)
    assert 0.5 < own["recall"] < 1.0 and own["fp_per_sample"] > 5


def _constant_points(src: Path, dst: Path) -> Path:
    """A copy of a dataroot whose every box has num_lidar_pts = 1, num_radar_pts = 0 (as the real mini tables)."""
    root = copy_dataroot(src, dst)
    path = root / VERSION / "sample_annotation.json"
    anns = json.loads(path.read_text())
    for a in anns:
        a["num_lidar_pts"], a["num_radar_pts"] = 1, 0
    path.write_text(json.dumps(anns))
    return root


def test_points_unknown_mode(synth_dataroot: Path, tmp_path: Path):
    """Constant point counts are detected as unknown; there the visible fraction replaces the point
    term, which would otherwise cut recall several times over."""
    assert read_frames(synth_dataroot, VERSION).points_known
    flat = _constant_points(synth_dataroot, tmp_path / "flat")
    gt = read_frames(flat, VERSION)
    assert not gt.points_known
    assert resolve_points("auto", gt) is False and resolve_points("known", gt) is True
    assert resolve_points("unknown", read_frames(synth_dataroot, VERSION)) is False
    with pytest.raises(ValueError, match="points must be one of"):
        resolve_points("maybe", gt)
    recall = {}
    for mode in ("auto", "known"):
        out = tmp_path / f"{mode}.json"
        assert motp_data(["detect", f"dataroot={flat}", f"version={VERSION}", "profile=megvii", f"out={out}",
                          f"points={mode}"]) == 0
        recall[mode] = _figures(flat, out)["recall"]
    assert recall["auto"] > 0.6 and recall["known"] < recall["auto"] / 3, recall


def test_detect_bad_input(tiny_dataroot: Path, tmp_path: Path, capsys):  # noqa: F811
    assert motp_data(["detect", f"dataroot={tmp_path / 'none'}", f"out={tmp_path / 'x.json'}"]) == 2
    assert "no such table folder" in capsys.readouterr().err
    assert motp_data(["detect", f"dataroot={tiny_dataroot}", "profile=nosuch", f"out={tmp_path / 'x.json'}"]) == 2
    assert "no detector profile 'nosuch'" in capsys.readouterr().err
    assert motp_data(["detect", f"dataroot={tiny_dataroot}"]) == 2
    assert "missing out=" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize("text, message", [
    ("profile:\n  points_unknown:\n    visible_fraction: [0.9, 0.8]\n", "visible_fraction must be 3 values"),
    ("profile:\n  siblings:\n    rate: {car: {car: 0.1}}\n", "siblings.rate"),
    ("profile:\n  class_score: {lorry: {logit_mean: 1.0, logit_per_m: 0.0, logit_std: 1.0}}\n", "lorry"),
    ("profile:\n  duplicates:\n    score_logit_std: wide\n",
     "profile.duplicates.score_logit_std='wide': expected a number"),
    ("profile:\n  range_of_view_m: 50.0\n", "unknown config key .*profile.range_of_view_m"),
    ("profile:\n  fp_per_sample: 10.0\n", "profile.fp_classes"),  # the default profile has no clutter classes
    ("profile: [1, 2\n", "bad.yaml: not a readable YAML"),
])
def test_profile_values_are_checked(tmp_path: Path, text: str, message: str):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_profile(str(bad))


def test_visible_fraction_scales_recall_per_range_bin(tiny_dataroot: Path):  # noqa: F811
    """Points unknown (the tiny dataroot's counts are one constant): a visible fraction of 0 in a
    range bin leaves no detection of the GT boxes in it."""
    from dataclasses import replace

    from streammotp.world.detect import detect_dataroot

    gt = read_frames(tiny_dataroot, VERSION)
    assert not gt.points_known
    prof = load_profile("centerpoint")
    prof = replace(prof, fp_per_sample=0.0, siblings=replace(prof.siblings, rate={}),
                   duplicates=replace(prof.duplicates, rate={}), score_min=0.0,
                   points_unknown=replace(prof.points_unknown, visible_fraction=(1.0, 0.0, 0.0)))
    res = detect_dataroot(gt, "centerpoint", prof, 0, False)
    dist = [np.hypot(b["translation"][0] - f.ego[0], b["translation"][1] - f.ego[1])
            for frames in gt.scenes for f in frames for b in res[f.sample_token]]
    assert dist and max(dist) < 21.0  # box noise may carry a detection just past 20 m
