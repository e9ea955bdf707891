"""``motp-data info`` as a real process: its JSON counts equal the devkit's, errors name the input."""

import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from streammotp.data.cli import main
from streammotp.nusc.classes import TRACKING_CLASSES, category_to_tracking_name

from conftest import REAL_VARIANT, SYNTH_VERSION
from data_fixtures import (TINY_VERSION, mini_det, mini_nusc, synth_det, synth_nusc, tiny_dataroot,  # noqa: F401
                           tiny_gt_det, tiny_nusc)


def motp_data(*args):
    return subprocess.run([sys.executable, "-m", "streammotp.data.cli", *args], capture_output=True, text=True,
                          timeout=120, env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})


def devkit_counts(nusc):
    ann = Counter(category_to_tracking_name(a["category_name"]) for a in nusc.sample_annotation)
    return {"scenes": len(nusc.scene), "samples": len(nusc.sample),
            "annotations": {c: ann.get(c, 0) for c in TRACKING_CLASSES}}


@pytest.mark.slow
def test_info_json_counts_equal_devkit_tiny(tiny_dataroot, tiny_nusc):
    r = motp_data("info", f"dataroot={tiny_dataroot}", f"version={TINY_VERSION}", "format=json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == devkit_counts(tiny_nusc)


@pytest.fixture(scope="module", params=[pytest.param("mini", marks=REAL_VARIANT, id="nuscenes-mini"),
                                        pytest.param("synth", id="synthetic")])
def info_root(request):
    """(dataroot, version, devkit NuScenes, GT detections with 0.3 m noise): the real mini keyframes or
    the synthetic dataroot."""
    name = request.param
    version = "v1.0-mini" if name == "mini" else SYNTH_VERSION
    return (request.getfixturevalue(f"{name}_dataroot"), version, request.getfixturevalue(f"{name}_nusc"),
            request.getfixturevalue(f"{name}_det"))


@pytest.mark.slow
def test_info_json_counts_equal_devkit_with_detections(info_root):
    dataroot, version, nusc, det_file = info_root
    r = motp_data("info", f"dataroot={dataroot}", f"version={version}", f"detections={det_file}", "format=json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    det = out.pop("detections")
    assert out == devkit_counts(nusc)
    kept = sum(d["kept"] for d in det["per_class"].values())
    matched = sum(d["matched"] for d in det["per_class"].values())
    assert kept == det["counters"]["kept"] == sum(out["annotations"].values())  # GT-derived boxes
    assert 0.99 * kept <= matched <= kept  # 0.3 m noise: nearly all match within 2 m


@pytest.mark.slow
def test_info_text_lists_splits_and_classes(info_root):
    dataroot, version, nusc, _ = info_root
    r = motp_data("info", f"dataroot={dataroot}", f"version={version}")
    assert r.returncode == 0, r.stderr
    if version == "v1.0-mini":
        assert "mini_train          7        284  (1 listed scenes absent)" in r.stdout
        assert "mini_val            2         81" in r.stdout
    else:  # the dataroot's own splits.json: every listed scene is there
        splits = json.loads((Path(dataroot) / version / "splits.json").read_text())
        keyframes = {s["name"]: s["nbr_samples"] for s in nusc.scene}
        for name, scenes in splits.items():
            assert re.search(rf"^{name} +{len(scenes)} +{sum(keyframes[s] for s in scenes)}$", r.stdout, re.M), name
    assert all(c in r.stdout for c in TRACKING_CLASSES)


@pytest.mark.slow
def test_info_errors(tmp_path):
    r = motp_data("info", "version=v1.0-mini")
    assert r.returncode == 2 and "missing dataroot=" in r.stderr
    r = motp_data("info", f"dataroot={tmp_path}", "version=v1.0-mini")
    assert r.returncode == 2 and f"{tmp_path}/v1.0-mini: no such table folder" in r.stderr
    r = motp_data("frobnicate")
    assert r.returncode == 2 and "unknown action 'frobnicate'" in r.stderr


@pytest.mark.parametrize("action", ["info", "synth", "detect"])
def test_action_help_prints_usage_and_defaults(action, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([action, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: motp-data {action}") and f"conf/data_{action}.yaml" in out
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("argv, says", [
    (["synth", "out={tmp}/s", "synth.bogus=1"], "motp-data synth: error: Could not override 'synth.bogus'"),
    (["synth", "out={tmp}/s", "synth.num_train_scenes=abc"], "synth.num_train_scenes='abc': expected an integer"),
    (["synth", "out={tmp}/s", "synth.frames_per_scene=1"], "synth.frames_per_scene must be >= 2, got 1"),
    (["synth", "out={tmp}/s", "synth.detectors=[nope]"], "synth.detectors: no detector profile 'nope'"),
    (["detect", "dataroot={tmp}", "bogus=1"], "motp-data detect: error: Could not override 'bogus'"),
    (["info", "dataroot={tmp}", "version=v", "bogus=1"], "motp-data info: error: Could not override 'bogus'"),
])
def test_bad_key_or_value_is_one_line_naming_it(argv, says, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "s").exists()  # nothing written
