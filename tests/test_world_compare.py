"""``python -m streammotp.world.realism --real-detections``: the figures on hand-made detections, the
pass / fail rules and exit codes, and the calibrated profiles against the real detectors in ../shared
(with a twin on test-made data)."""

import json
from pathlib import Path

import numpy as np
import pytest

from streammotp.world import compare
from streammotp.world.realism import judge, load_reference, main

from data_fixtures import TINY_VERSION, gt_detections, tiny_dataroot, write_json  # noqa: F401

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "nuscenes-mini-keyframes" / "detections"


def _shifted(det: dict, dx: float) -> dict:
    out = json.loads(json.dumps(det))
    for boxes in out["results"].values():
        for b in boxes:
            b["translation"][0] += dx
    return out


def _figures(dataroot: Path, version: str, path: Path) -> dict[str, compare.Figure]:
    ref = load_reference(dataroot, version, path)
    return {f.name: f for f in compare.figures(ref.matched)}


def test_a_copy_of_the_gt_scores_recall_one_and_no_error(tiny_dataroot: Path, tmp_path: Path):  # noqa: F811
    det = write_json(tmp_path / "gt.json", gt_detections(tiny_dataroot, TINY_VERSION))
    f = _figures(tiny_dataroot, TINY_VERSION, det)
    recalls = [v.value for k, v in f.items() if k.startswith("recall/") and v.n]
    assert recalls and all(r == 1.0 for r in recalls)
    for k, v in f.items():
        if k.split("/")[0] in ("centre_err_mean", "centre_err_p90", "size_err_mean", "size_err_p90",
                               "yaw_err_mean", "yaw_err_p90", "yaw_flip_rate") and v.n:
            assert v.value == pytest.approx(0.0, abs=1e-9), k
        if k.startswith(("fp_per_sample/", "confusion/")) or k == "duplicates_per_tp":
            assert v.value == 0.0 or v.n == 0, k
    assert f["boxes_per_sample"].value > 0


def test_a_shifted_copy_shows_the_shift(tiny_dataroot: Path, tmp_path: Path):  # noqa: F811
    gt = gt_detections(tiny_dataroot, TINY_VERSION)
    f = _figures(tiny_dataroot, TINY_VERSION, write_json(tmp_path / "s.json", _shifted(gt, 0.5)))
    means = [v.value for k, v in f.items() if k.startswith("centre_err_mean/") and v.n]
    assert means and all(m == pytest.approx(0.5) for m in means)
    assert all(v.value == 1.0 for k, v in f.items() if k.startswith("recall/") and v.n)
    f = _figures(tiny_dataroot, TINY_VERSION, write_json(tmp_path / "far.json", _shifted(gt, 2.5)))
    assert all(v.value == 0.0 for k, v in f.items() if k.startswith("recall/") and v.n)
    assert sum(v.value for k, v in f.items() if k.startswith("fp_per_sample/")) > 0


def test_duplicates_and_confusions(tiny_dataroot: Path, tmp_path: Path):  # noqa: F811
    """A second car box 1 m beside each GT car is a duplicate; a truck box on each GT car a confusion."""
    gt = gt_detections(tiny_dataroot, TINY_VERSION)
    n_car = 0
    for boxes in gt["results"].values():
        extra = []
        for b in boxes:
            if b["detection_name"] == "car":
                n_car += 1
                dup = json.loads(json.dumps(b))
                dup["translation"][1] += 1.0
                dup["detection_score"] = b["detection_score"] / 2
                truck = json.loads(json.dumps(b))
                truck["detection_name"], truck["detection_score"] = "truck", 0.01
                extra += [dup, truck]
        boxes += extra
    f = _figures(tiny_dataroot, TINY_VERSION, write_json(tmp_path / "d.json", gt))
    n_tp = f["duplicates_per_tp"].n
    assert f["duplicates_per_tp"].value == pytest.approx(n_car / n_tp)
    assert f["confusion/car"].value == 1.0 and f["confusion/pedestrian"].value == 0.0


def test_judging_rules():
    fig = lambda kind, v, n, sample=None: compare.Figure("x", kind, v, n, sample)  # noqa: E731
    assert compare.judge(fig("rate", 0.50, 100), fig("rate", 0.59, 100)).passed
    assert not compare.judge(fig("rate", 0.50, 100), fig("rate", 0.61, 100)).passed
    assert compare.judge(fig("rate", 0.02, 100), fig("rate", 0.03, 100)).passed          # small rate: absolute
    assert not compare.judge(fig("rate", 0.02, 100), fig("rate", 0.035, 100)).passed
    small = compare.judge(fig("rate", 0.50, 29), fig("rate", 0.9, 29))
    assert not small.judged and small.passed is None                                      # reported, not judged
    assert not compare.judge(fig("count", 0.0, 0), fig("count", 5.0, 40)).passed         # a count: either side
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, 500), rng.normal(0.5, 1, 500)
    assert compare.judge(fig("ks", np.nan, 500, a), fig("ks", np.nan, 500, a[::-1])).passed
    assert not compare.judge(fig("ks", np.nan, 500, a), fig("ks", np.nan, 500, b)).passed
    assert compare.ks_distance(a, b) == pytest.approx(0.2, abs=0.06)


def test_exit_codes(synth_dataroot: Path, tmp_path: Path, capsys):
    """0: every judged figure passes (a file against itself); 1: some fail (shifted by 0.4 m); 2: bad
    input, naming the file."""
    version = "v1.0-trainval"
    real = synth_dataroot / "detections" / "centerpoint.json"
    base = ["--real-detections", str(real), "--dataroot", str(synth_dataroot), "--version", version]
    out = tmp_path / "v.json"
    assert main([*base, "--candidate", str(real), "--json", str(out)]) == 0
    verdicts = json.loads(out.read_text())
    assert verdicts["passed"] and verdicts["judged"] > 30 and not verdicts["failed"]
    shifted = write_json(tmp_path / "shifted.json", _shifted(json.loads(real.read_text()), 0.4))
    assert main([*base, "--candidate", str(shifted), "--json", str(out)]) == 1
    assert "centre_err_mean/0-20m" in json.loads(out.read_text())["failed"]
    capsys.readouterr()
    assert main([*base, "--candidate", str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in capsys.readouterr().err
    (tmp_path / "broken.json").write_text("{")
    assert main(["--real-detections", str(tmp_path / "broken.json"), "--dataroot", str(synth_dataroot),
                 "--version", version, "--profile", "megvii"]) == 2
    assert "broken.json: not valid JSON" in capsys.readouterr().err


def test_a_profile_passes_against_its_own_draw(synth_dataroot: Path):
    """The twin of the real-data test on test-made data: synthesis's centerpoint file as the
    reference, the centerpoint profile applied again (3 other draws, as the command does) as the
    candidate, with the point counts the synthetic GT has. A reference is one draw, so a figure over
    a small population (2 scenes: a truck or two) may miss by sampling noise alone."""
    from streammotp.world.detect import load_profile, read_frames
    from streammotp.world.realism import profile_detections

    version = "v1.0-trainval"
    ref = load_reference(synth_dataroot, version, synth_dataroot / "detections" / "centerpoint.json")
    gt = read_frames(synth_dataroot, version)
    prof = load_profile("centerpoint")
    c = judge(ref, [profile_detections(ref, gt, "centerpoint", prof, s, True) for s in (1, 2, 3)], "again")
    judged = [v for v in c.verdicts if v.judged]
    failed = [v for v in judged if not v.passed]
    assert len(judged) > 40 and len(failed) <= 0.05 * len(judged), failed
    assert all(v.n_reference < 150 for v in failed), failed


@pytest.mark.shared
@pytest.mark.synthetic_twin("test_a_profile_passes_against_its_own_draw")
@pytest.mark.parametrize("profile,real", [("centerpoint", "centerpoint_mini_train_0553_0796.json"),
                                          ("megvii", "megvii_mini_train.json")])
def test_calibrated_profiles_pass_against_the_real_detectors(mini_dataroot: Path, tmp_path: Path, profile: str,
                                                             real: str):
    """The acceptance check of docs/realism.md, on the real mini_train GT and detections (points unknown)."""
    out = tmp_path / "v.json"
    assert main(["--real-detections", str(REAL / real), "--profile", profile, "--json", str(out)]) == 0
    v = json.loads(out.read_text())
    assert v["passed"] and v["judged"] >= 50 and "points unknown" in v["candidate"]
    assert v["centre_samples"] < v["samples"]  # alignment.json beside the file: fitted samples only
