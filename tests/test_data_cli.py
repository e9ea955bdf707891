"""``motp-data info`` as a real process: its JSON counts equal the devkit's, errors name the input."""

import json
import subprocess
import sys
from collections import Counter

import pytest

from streammotp.data.cli import main
from streammotp.nusc.classes import TRACKING_CLASSES, category_to_tracking_name

from data_fixtures import TINY_VERSION, mini_det, mini_nusc, tiny_dataroot, tiny_gt_det, tiny_nusc  # noqa: F401


def motp_data(*args):
    return subprocess.run([sys.executable, "-m", "streammotp.data.cli", *args], capture_output=True, text=True,
                          timeout=120, env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})


def devkit_counts(nusc):
    ann = Counter(category_to_tracking_name(a["category_name"]) for a in nusc.sample_annotation)
    return {"scenes": len(nusc.scene), "samples": len(nusc.sample),
            "annotations": {c: ann.get(c, 0) for c in TRACKING_CLASSES}}


def test_info_json_counts_equal_devkit_tiny(tiny_dataroot, tiny_nusc):
    r = motp_data("info", f"dataroot={tiny_dataroot}", f"version={TINY_VERSION}", "format=json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == devkit_counts(tiny_nusc)


@pytest.mark.shared
def test_info_json_counts_equal_devkit_mini_with_detections(mini_dataroot, mini_nusc, mini_det):
    r = motp_data("info", f"dataroot={mini_dataroot}", "version=v1.0-mini", f"detections={mini_det}", "format=json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    det = out.pop("detections")
    assert out == devkit_counts(mini_nusc)
    kept = sum(d["kept"] for d in det["per_class"].values())
    matched = sum(d["matched"] for d in det["per_class"].values())
    assert kept == det["counters"]["kept"] == sum(out["annotations"].values())  # GT-derived boxes
    assert 0.99 * kept <= matched <= kept  # 0.3 m noise: nearly all match within 2 m


@pytest.mark.shared
def test_info_text_lists_splits_and_classes(mini_dataroot):
    r = motp_data("info", f"dataroot={mini_dataroot}", "version=v1.0-mini")
    assert r.returncode == 0, r.stderr
    assert "mini_train          7        284  (1 listed scenes absent)" in r.stdout
    assert "mini_val            2         81" in r.stdout
    assert all(c in r.stdout for c in TRACKING_CLASSES)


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
