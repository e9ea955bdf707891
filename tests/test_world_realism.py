"""Realism measured against the real nuScenes-mini keyframes, or, without ../shared, against their
figures as docs/realism.md records them (the real variant checks that the record still holds).

The bounds are loose on purpose (two synthetic scenes are a small sample); docs/realism.md has the
full table on a larger synthetic set."""

from pathlib import Path

import numpy as np
import pytest

from conftest import REAL_VARIANT
from data_fixtures import tiny_dataroot  # noqa: F401
from streammotp.world.realism import main, measure

REAL_MINI = {  # docs/realism.md, the "real" rows (nine nuScenes-mini scenes), as rounded there
    "car": {"moving_frac": 0.28, "per_frame": 15.32},
    "pedestrian": {"moving_frac": 0.76, "per_frame": 8.00, "speed_p90": 1.54},
}


def _figures(stats: dict) -> dict:
    """The real figures the bounds below compare with, in REAL_MINI's layout."""
    out = {c: {"moving_frac": stats[c]["moving_frac"], "per_frame": stats[c]["per_frame"]} for c in REAL_MINI}
    out["pedestrian"]["speed_p90"] = stats["pedestrian"]["speed"]["p90"]
    return out


@pytest.fixture(scope="module", params=[pytest.param("mini", marks=REAL_VARIANT, id="nuscenes-mini"),
                                        pytest.param("recorded", id="recorded-figures")])
def stats(request, synth_dataroot: Path):
    """(synthetic stats, real figures): measured on the mini keyframes, or REAL_MINI."""
    synth = measure(synth_dataroot)
    assert synth["_meta"]["version"] == "v1.0-trainval"
    if request.param == "recorded":
        return synth, REAL_MINI
    real = measure(request.getfixturevalue("mini_dataroot"))
    assert real["_meta"]["version"] == "v1.0-mini"
    figures = _figures(real)
    for c, want in REAL_MINI.items():
        assert figures[c] == pytest.approx(want, abs=0.005), f"docs/realism.md's real {c} row is out of date"
    return synth, figures


def _ratio(a: float, b: float) -> float:
    return a / b if b else np.inf


def test_motion_and_density_are_plausible(stats):
    synth, real = stats
    # pedestrians walk at walking speed, cars reach city speeds
    assert 0.6 < _ratio(synth["pedestrian"]["speed"]["p90"], real["pedestrian"]["speed_p90"]) < 1.6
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


@pytest.mark.parametrize("real", [pytest.param("mini_dataroot", marks=REAL_VARIANT, id="nuscenes-mini"),
                                  pytest.param("tiny_dataroot", id="hand-made")])
def test_realism_command_prints_a_table(synth_dataroot: Path, real: str, request, tmp_path: Path, capsys):
    """The side-by-side command on the synthetic dataroot and a "real" one: the mini keyframes, or the
    hand-made tiny dataroot standing in for them."""
    out = tmp_path / "r.json"
    assert main(["--synth", str(synth_dataroot), "--real", str(request.getfixturevalue(real)), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| car | synth |" in text and "| pedestrian | real |" in text
    assert out.exists()


def test_missing_table_is_named(tmp_path: Path):
    (tmp_path / "v1.0-mini").mkdir()
    with pytest.raises(FileNotFoundError, match="category"):
        measure(tmp_path)
