"""Realism measured against the real nuScenes-mini keyframes (skips when ../shared is absent).

The bounds are loose on purpose (two synthetic scenes are a small sample); docs/realism.md has the
full table on a larger synthetic set."""

from pathlib import Path

import numpy as np
import pytest

from streammotp.world.realism import main, measure


@pytest.fixture(scope="module")
def stats(synth_dataroot: Path, mini_dataroot: Path):
    return measure(synth_dataroot), measure(mini_dataroot)


def _ratio(a: float, b: float) -> float:
    return a / b if b else np.inf


@pytest.mark.shared
def test_motion_and_density_are_plausible(stats):
    synth, real = stats
    assert synth["_meta"]["version"] == "v1.0-trainval" and real["_meta"]["version"] == "v1.0-mini"
    # pedestrians walk at walking speed, cars reach city speeds
    assert 0.6 < _ratio(synth["pedestrian"]["speed"]["p90"], real["pedestrian"]["speed"]["p90"]) < 1.6
    assert 3.0 < synth["car"]["speed"]["p90"] < 16.0
    assert synth["car"]["speed"]["p99"] < 20.0 and synth["pedestrian"]["speed"]["p99"] < 3.0
    # similar crowding inside the evaluation range
    for c in ("car", "pedestrian"):
        assert 0.33 < _ratio(synth[c]["per_frame"], real[c]["per_frame"]) < 3.0, c
    # parked and moving objects both exist, in comparable shares
    for c in ("car", "pedestrian"):
        assert abs(synth[c]["moving_frac"] - real[c]["moving_frac"]) < 0.35, c
    # tracks span a good part of a 40-keyframe scene, as in nuScenes
    assert 10 < synth["car"]["track_len"]["mean"] < 40
    # accelerations stay physical
    assert synth["car"]["accel"]["p99"] < 8.0


@pytest.mark.shared
def test_realism_command_prints_a_table(synth_dataroot: Path, mini_dataroot: Path, tmp_path: Path, capsys):
    out = tmp_path / "r.json"
    assert main(["--synth", str(synth_dataroot), "--real", str(mini_dataroot), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| car | synth |" in text and "| pedestrian | real |" in text
    assert out.exists()


def test_missing_table_is_named(tmp_path: Path):
    (tmp_path / "v1.0-mini").mkdir()
    with pytest.raises(FileNotFoundError, match="category"):
        measure(tmp_path)
