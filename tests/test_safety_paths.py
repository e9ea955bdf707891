"""No data overwritten, nothing written outside its folder: ``motp-data synth`` refuses a folder that
already holds a dataroot (unless ``force=true``) and names that would leave ``out``; scene names that
become file names cannot leave their folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from data_fixtures import TINY_VERSION, copy_dataroot, tiny_dataroot, tok  # noqa: F401
from streammotp.world.cli import main as synth

SMALL = ["progress=false", "synth.num_train_scenes=1", "synth.num_val_scenes=1", "synth.frames_per_scene=6",
         "synth.detectors=[gt]"]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("holds", ["tables", "version_folder", "detections"])
def test_synth_refuses_a_folder_holding_nuscenes_data(tiny_dataroot, tmp_path, capsys, holds):  # noqa: F811
    if holds == "detections":
        out = tmp_path / "root"
        (out / "detections").mkdir(parents=True)
        (out / "detections" / "mine.json").write_text('{"meta": {}, "results": {}}')
    else:
        out = copy_dataroot(tiny_dataroot, tmp_path / "root")
        out = out / TINY_VERSION if holds == "version_folder" else out
    before = _snapshot(tmp_path)
    assert synth([f"out={out}", *SMALL]) == 2
    err = capsys.readouterr().err
    assert "already holds nuScenes data" in err and "force=true" in err, err
    assert _snapshot(tmp_path) == before, "a refused synth changed the folder"


def test_synth_with_force_overwrites(tiny_dataroot, tmp_path):  # noqa: F811
    out = copy_dataroot(tiny_dataroot, tmp_path / "root")
    assert synth([f"out={out}", "force=true", *SMALL]) == 0
    names = {s["name"] for s in json.loads((out / "v1.0-trainval" / "scene.json").read_text())}
    assert names and not names & {"scene-0001", "scene-0002"}, "the synthetic scenes replace the tiny ones"
    assert (out / "detections" / "gt.json").is_file()


@pytest.mark.parametrize("override", ["synth.version=../escaped-v1.0-trainval", "synth.detectors=[../../escaped]",
                                      "synth.version=.hidden-trainval"])
def test_synth_never_writes_outside_out(tmp_path, capsys, override):
    out = tmp_path / "a" / "b"
    assert synth([f"out={out}", *SMALL, override]) == 2
    assert "is not a plain file name" in capsys.readouterr().err
    assert not any(tmp_path.rglob("*.json")) and not (tmp_path / "a").exists()


@pytest.mark.parametrize("name", ["../../escaped", "/abs/x", ".."])
def test_scene_names_that_become_files_stay_in_their_folder(tiny_dataroot, tmp_path, name):  # noqa: F811
    """motp-viz / motp-eval figures are named after the scene: a name with '/' or '..' writes in the folder."""
    from streammotp.viz.scene_figures import render_scene

    root = copy_dataroot(tiny_dataroot, tmp_path / "deep" / "er" / "root")
    path = root / TINY_VERSION / "scene.json"
    scenes = json.loads(path.read_text())
    next(s for s in scenes if s["token"] == tok("scene-0002"))["name"] = name
    path.write_text(json.dumps(scenes))
    samples = [s["token"] for s in json.loads((root / TINY_VERSION / "sample.json").read_text())
               if s["scene_token"] == tok("scene-0002")]
    results = tmp_path / "results.json"
    results.write_text(json.dumps({"meta": {}, "results": {t: [] for t in samples}}))
    out = tmp_path / "deep" / "er" / "figs"
    written = render_scene(root, TINY_VERSION, results, out, scene=name, frames="0", gif=True)
    assert len(written) == 2
    for p in written:
        assert p.parent == out and p.is_file(), p
    outside = [p for p in tmp_path.rglob("*") if p.suffix in (".png", ".gif") and p.parent != out and root not in p.parents]
    assert not outside, outside
