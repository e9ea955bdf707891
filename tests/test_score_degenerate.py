"""Degenerate tracking results are scored and warned about: a submission whose every track is one
frame long (what an under-trained model gives at a tiny sweep scale) logs the warning the cell's
evaluation shows; the same boxes with their tracks kept do not."""

from __future__ import annotations

import logging

import numpy as np

from data_fixtures import TINY_TRAIN, TINY_VERSION, tiny_dataroot  # noqa: F401
from score_fixtures import GTTables, make_submission
from streammotp.evaluation import score

WARNED = "streammotp.evaluation.degenerate"


def _warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == WARNED and r.levelno == logging.WARNING]


def test_every_track_one_frame_long_is_warned(tiny_dataroot, caplog):  # noqa: F811
    sub = make_submission(GTTables(tiny_dataroot, TINY_VERSION), ["scene-0001"], score="const")
    frames = [b for boxes in sub["results"].values() for b in boxes]
    assert len(frames) > len({b["tracking_id"] for b in frames}), "the GT tracks span several frames"
    with caplog.at_level(logging.WARNING, logger=WARNED):
        kept = score(tiny_dataroot, TINY_VERSION, TINY_TRAIN, sub)
    assert kept["amota"] > 0 and _warnings(caplog) == []

    for k, box in enumerate(frames):  # the same boxes, each its own track: nothing associated
        box["tracking_id"] = f"once-{k}"
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger=WARNED):
        once = score(tiny_dataroot, TINY_VERSION, TINY_TRAIN, sub)
    assert once["amota"] < kept["amota"]
    (msg,) = _warnings(caplog)
    assert f"every one of its {len(frames)} tracks is one frame long" in msg and "train longer" in msg


def test_amota_zero_is_warned(tiny_dataroot, caplog):  # noqa: F811
    sub = make_submission(GTTables(tiny_dataroot, TINY_VERSION), ["scene-0001"], classes={"nothing"})
    with caplog.at_level(logging.WARNING, logger=WARNED):
        m = score(tiny_dataroot, TINY_VERSION, TINY_TRAIN, sub)
    assert m["amota"] == 0.0
    (msg,) = _warnings(caplog)
    assert "AMOTA is 0 (0 boxes in 0 tracks)" in msg


def test_reason_without_amota_names_the_one_frame_tracks():
    """Metrics that hold no AMOTA (a prediction-only score) still get the one-frame reason, not a TypeError."""
    from streammotp.evaluation.degenerate import degenerate_reason
    from streammotp.evaluation.submission import SampleBoxes

    one = SampleBoxes(xyz=np.zeros((2, 3)), cls=np.zeros(2, np.int64), score=[0.9, 0.8], track_id=["a", "b"],
                      num_pts=np.full(2, -1))
    assert degenerate_reason({"s0": one}, {}) == ("every one of its 2 tracks is one frame long: nothing was "
                                                  "associated from frame to frame")
