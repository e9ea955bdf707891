"""Tracks as the devkit's ``create_tracks`` builds them: per-track score averaging, then interpolation.

A frame is a list of boxes ``(tracking_id, class index, x, y, score)`` in the devkit's order: the
file (or ``sample['anns']``) order, then the interpolated boxes in order of their track's first
appearance in the scene. Arithmetic follows the devkit's expressions, so values are bit-identical
(including its ratio convention: ``ratio = (t_right - t) / (t_right - t_left)`` weights the *right*
box, so a gap is filled mirror-wise, as nuscenes-devkit 1.2.0 does it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

Box = tuple[Any, int, float, float, float]
Frame = list[Box]


def average_track_scores(frames: list[Frame]) -> list[Frame]:
    """Replace every box's score by the mean score of its tracking_id within the scene (all classes)."""
    scores: dict[Any, list[float]] = {}
    for frame in frames:
        for b in frame:
            scores.setdefault(b[0], []).append(b[4])
    mean = {tid: float(np.mean(s)) for tid, s in scores.items()}
    return [[(b[0], b[1], b[2], b[3], mean[b[0]]) for b in frame] for frame in frames]


def interpolate_tracks(frames: list[Frame], timestamps: list[int]) -> list[Frame]:
    """Fill every keyframe between a track's first and last box where it has none (new lists returned)."""
    by_id: dict[Any, list[tuple[int, Box]]] = {}
    for fi, frame in enumerate(frames):
        for b in frame:
            by_id.setdefault(b[0], []).append((fi, b))
    out = [list(frame) for frame in frames]
    for seq in by_id.values():
        for (fa, ba), (fb, bb) in zip(seq, seq[1:]):
            if fb - fa < 2:
                continue
            ta, tb = timestamps[fa], timestamps[fb]
            for f in range(fa + 1, fb):
                r = float(tb - timestamps[f]) / (tb - ta)
                out[f].append((
                    bb[0], bb[1],
                    (1.0 - r) * ba[2] + r * bb[2],
                    (1.0 - r) * ba[3] + r * bb[3],
                    (1.0 - r) * ba[4] + r * bb[4],
                ))
    return out
