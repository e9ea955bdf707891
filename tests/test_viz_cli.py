"""motp-viz on a dataroot's GT with a tracking submission and a prediction file in DESIGN.md's formats."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import REAL_VARIANT
from streammotp.data.tables import read_dataroot
from streammotp.nusc.classes import TRACKING_CLASSES
from streammotp.nusc.geometry import yaw_to_quaternion
from streammotp.viz import cli, scene_figures


@pytest.fixture(scope="module", params=[
    pytest.param(("mini_dataroot", "v1.0-mini"), marks=REAL_VARIANT, id="nuscenes-mini"),
    pytest.param(("synth_dataroot", "v1.0-trainval"), id="synthetic")])
def run_files(request, tmp_path_factory):
    """A submission of one scene made from its GT (ids = instances) and K=3 constant-velocity futures,
    on the real nuScenes-mini keyframes (deselected when absent) and on a synthetic dataroot."""
    fixture, version = request.param
    dataroot = request.getfixturevalue(fixture)
    root = read_dataroot(dataroot, version)
    scene = root.scenes[0]
    out = tmp_path_factory.mktemp(f"viz_files_{fixture}")
    results, preds = {}, {}
    for f, token in enumerate(scene.sample_tokens):
        boxes, agents = [], []
        for a in np.flatnonzero(scene.ann_frame == f):
            inst = int(scene.ann_inst[a])
            name = TRACKING_CLASSES[int(scene.instance_cls[inst])]
            xy = scene.ann_xyz[a, :2]
            prev = np.flatnonzero((scene.ann_inst == inst) & (scene.ann_frame == f - 1))
            vel = (xy - scene.ann_xyz[prev[0], :2]) / 0.5 if len(prev) else np.zeros(2)
            boxes.append({"sample_token": token, "translation": scene.ann_xyz[a].tolist(),
                          "size": scene.ann_wlh[a].tolist(), "rotation": yaw_to_quaternion(scene.ann_yaw[a]).tolist(),
                          "velocity": vel.tolist(), "tracking_id": f"t{inst}", "tracking_name": name,
                          "tracking_score": 0.9})
            steps = np.arange(1, 7)[:, None] * 0.5
            modes = [xy + steps * (vel * s) for s in (1.0, 0.5, 1.5)]
            agents.append({"tracking_id": f"t{inst}", "tracking_name": name, "tracking_score": 0.9,
                           "translation": scene.ann_xyz[a].tolist(), "modes": [m.tolist() for m in modes],
                           "probs": [0.6, 0.2, 0.2]})
        results[token] = boxes
        preds[token] = agents
    (out / "tracking_results.json").write_text(json.dumps({"meta": {}, "results": results}))
    (out / "predictions.json").write_text(json.dumps({"meta": {"dt": 0.5, "horizon": 6, "k": 3}, "results": preds}))
    return {"dataroot": dataroot, "version": version, "scene": scene.name, "dir": out, "n": scene.num_frames}


def _pixels(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def test_png_per_frame_differs_between_frames(run_files, tmp_path, capsys):
    d = run_files["dir"]
    rc = cli.main(["--dataroot", str(run_files["dataroot"]), "--version", run_files["version"],
                   "--results", str(d / "tracking_results.json"), "--predictions", str(d / "predictions.json"),
                   "--scene", run_files["scene"], "--frames", "5,20", "--out", str(tmp_path), "--gif", "--formats", "png"])
    assert rc == 0
    a, b = tmp_path / f"{run_files['scene']}_f005.png", tmp_path / f"{run_files['scene']}_f020.png"
    assert a.stat().st_size > 10_000 and b.stat().st_size > 10_000
    pa, pb = _pixels(a), _pixels(b)
    assert pa.shape == pb.shape
    assert (np.abs(pa - pb).sum(-1) > 0).mean() > 0.01  # more than the title changed
    # the picture shows the paper's colours: predicted best mode blue, GT future red
    blue = np.array([31, 119, 180])
    red = np.array([214, 39, 40])
    assert (np.abs(pa - blue).sum(-1) < 30).sum() > 50
    assert (np.abs(pa - red).sum(-1) < 30).sum() > 50
    from PIL import Image

    gif = Image.open(tmp_path / f"{run_files['scene']}.gif")
    assert gif.n_frames == 2


def test_counts_match_inputs(run_files):
    from streammotp.viz import bev
    from streammotp.viz.inputs import load_boxes, load_predictions
    from matplotlib.figure import Figure

    root = read_dataroot(run_files["dataroot"], run_files["version"])
    sc = root.scenes[root.scene_by_name()[run_files["scene"]]]
    tracks = load_boxes(run_files["dir"] / "tracking_results.json", sc.sample_tokens)
    preds = load_predictions(run_files["dir"] / "predictions.json", sc.sample_tokens)
    ax = Figure().add_subplot(1, 1, 1)
    counts = bev.draw_frame(ax, sc, 10, tracks, preds)
    n = int((sc.ann_frame == 10).sum())
    assert counts["tracks"] == n and counts["agents"] == n and counts["gt"] == n
    # every agent at its own GT box matches it; those with 6 future GT steps or fewer still get a red line
    assert 0 < counts["gt_futures"] <= n


def test_bad_inputs_name_the_problem(run_files, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"results": {"nope": []}}))
    rc = cli.main(["--dataroot", str(run_files["dataroot"]), "--version", run_files["version"], "--results", str(bad),
                   "--scene", run_files["scene"], "--out", str(tmp_path)])
    assert rc == 2 and "none of the scene's" in capsys.readouterr().err
    rc = cli.main(["--dataroot", str(run_files["dataroot"]), "--version", run_files["version"],
                   "--results", str(run_files["dir"] / "tracking_results.json"), "--scene", "scene-9999"])
    assert rc == 2 and "scene-9999" in capsys.readouterr().err
    with pytest.raises(Exception, match="out of range"):
        scene_figures.parse_frames("99", 40)


def test_console_script_runs(run_files, tmp_path):
    exe = [sys.executable, "-m", "streammotp.viz.cli"]
    proc = subprocess.run([*exe, "--dataroot", str(run_files["dataroot"]), "--version", run_files["version"],
                           "--results", str(run_files["dir"] / "tracking_results.json"), "--frames", "0",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert sorted(line.rsplit("_", 1)[-1] for line in proc.stdout.split()) == ["f000.pdf", "f000.png", "f000.svg"]
