"""No data overwritten, nothing written outside its folder: ``motp-data synth`` refuses a folder that
already holds a dataroot (unless ``force=true``) and names that would leave ``out``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from data_fixtures import TINY_VERSION, copy_dataroot, tiny_dataroot  # noqa: F401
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
