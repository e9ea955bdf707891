"""What a picture is drawn from: a dataroot's GT, a tracking submission and a prediction file.

Only the file formats of docs/design.md are read, so any run's files (ours, the Kalman baseline's, or a
submission from elsewhere) can be drawn. Errors name the file and the first bad entry.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.cli_errors import InputError
from streammotp.data.tables import SceneGT
from streammotp.nusc.geometry import quaternion_to_yaw
from streammotp.nusc.jsonfile import load_json


class VizInputError(InputError, ValueError):
    """A tracking / prediction / detection file the viz cannot draw."""


@dataclass
class FrameBoxes:
    """Boxes of one sample: ``n`` boxes, global frame."""

    xyz: np.ndarray  # float64 [n, 3]
    wlh: np.ndarray  # float64 [n, 3]
    yaw: np.ndarray  # float64 [n]
    name: list[str]
    score: np.ndarray  # float64 [n]
    ids: list[str]  # tracking_id ('' for detections)

    @staticmethod
    def empty() -> "FrameBoxes":
        return FrameBoxes(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), [], np.zeros(0), [])


@dataclass
class FramePredictions:
    """Predicted futures of one sample: ``n`` agents, ``K`` modes, ``T`` steps, global xy."""

    xy: np.ndarray  # float64 [n, 2] current position
    modes: np.ndarray  # float64 [n, K, T, 2]
    probs: np.ndarray  # float64 [n, K]
    name: list[str]
    ids: list[str]


def _load_json(path: Path, what: str) -> dict[str, Any]:
    data = load_json(path, VizInputError, f"no such {what} file")
    if not isinstance(data, dict) or not isinstance(data.get("results"), dict):
        raise VizInputError(f"{path}: a {what} file is an object with a 'results' mapping sample_token -> list")
    return data


def result_tokens(path: str | Path) -> set[str]:
    """The sample tokens a tracking submission has results for."""
    return set(_load_json(Path(path), "tracking")["results"])


def _boxes(path: Path, token: str, entries: list[dict], with_ids: bool) -> FrameBoxes:
    if not entries:
        return FrameBoxes.empty()
    try:
        xyz = np.array([e["translation"] for e in entries], dtype=np.float64).reshape(-1, 3)
        wlh = np.array([e["size"] for e in entries], dtype=np.float64).reshape(-1, 3)
        yaw = quaternion_to_yaw(np.array([e["rotation"] for e in entries], dtype=np.float64).reshape(-1, 4))
        name_key, score_key = ("tracking_name", "tracking_score") if with_ids else ("detection_name", "detection_score")
        names = [str(e[name_key]) for e in entries]
        score = np.array([e.get(score_key, 1.0) for e in entries], dtype=np.float64)
        ids = [str(e["tracking_id"]) for e in entries] if with_ids else [""] * len(entries)
    except (KeyError, TypeError, ValueError) as err:
        raise VizInputError(f"{path}: sample {token}: malformed box ({type(err).__name__}: {err})") from None
    return FrameBoxes(xyz, wlh, yaw, names, score, ids)


def load_boxes(path: str | Path, sample_tokens: list[str], *, tracking: bool = True) -> dict[str, FrameBoxes]:
    """Boxes of the given samples from a tracking (``tracking=True``) or detection submission.

    Samples absent from the file get no boxes; a scene none of whose samples is present is an error
    (wrong file for this dataroot).
    """
    path = Path(path)
    data = _load_json(path, "tracking" if tracking else "detection")
    res = data["results"]
    present = [t for t in sample_tokens if t in res]
    if sample_tokens and not present:
        raise VizInputError(f"{path}: none of the scene's {len(sample_tokens)} samples is in the file "
                            f"(first expected {sample_tokens[0]}); is it for this dataroot?")
    return {t: _boxes(path, t, res.get(t) or [], tracking) for t in sample_tokens}


def load_predictions(path: str | Path, sample_tokens: list[str]) -> dict[str, FramePredictions]:
    """Predicted modes of the given samples (docs/design.md prediction file)."""
    path = Path(path)
    data = _load_json(path, "prediction")
    res = data["results"]
    if sample_tokens and not any(t in res for t in sample_tokens):
        raise VizInputError(f"{path}: none of the scene's samples is in the prediction file "
                            f"(first expected {sample_tokens[0]})")
    out = {}
    for token in sample_tokens:
        entries = res.get(token) or []
        try:
            modes = [np.asarray(e["modes"], dtype=np.float64) for e in entries]
            shapes = {m.shape for m in modes}
            if len(shapes) > 1:
                raise ValueError(f"modes of different shapes {sorted(shapes)}")
            if modes and (modes[0].ndim != 3 or modes[0].shape[-1] != 2):
                raise ValueError(f"modes must be K x T x 2, got {modes[0].shape}")
            probs = np.array([e["probs"] for e in entries], dtype=np.float64)
            if modes and probs.shape != (len(entries), modes[0].shape[0]):
                raise ValueError(f"probs of shape {probs.shape} for {len(entries)} agents x {modes[0].shape[0]} modes")
            out[token] = FramePredictions(
                xy=np.array([e["translation"][:2] for e in entries], dtype=np.float64).reshape(-1, 2),
                modes=np.stack(modes) if modes else np.zeros((0, 0, 0, 2)),
                probs=probs.reshape(len(entries), -1),
                name=[str(e["tracking_name"]) for e in entries],
                ids=[str(e.get("tracking_id", "")) for e in entries],
            )
        except (KeyError, TypeError, ValueError) as err:
            raise VizInputError(f"{path}: sample {token}: malformed prediction ({type(err).__name__}: {err})") from None
    return out


def gt_boxes(scene: SceneGT, frame: int) -> FrameBoxes:
    """GT boxes (tracking classes) of one keyframe; ids are instance tokens."""
    from streammotp.nusc.classes import TRACKING_CLASSES

    sel = np.flatnonzero(scene.ann_frame == frame)
    inst = scene.ann_inst[sel]
    return FrameBoxes(
        xyz=scene.ann_xyz[sel].astype(np.float64), wlh=scene.ann_wlh[sel].astype(np.float64),
        yaw=scene.ann_yaw[sel].astype(np.float64),
        name=[TRACKING_CLASSES[int(scene.instance_cls[i])] for i in inst],
        score=np.ones(len(sel)), ids=[scene.instance_tokens[int(i)] for i in inst],
    )


def gt_future(scene: SceneGT, frame: int, steps: int) -> dict[str, np.ndarray]:
    """instance token -> GT global xy at keyframes ``frame+1 .. frame+steps`` (only those that exist)."""
    out: dict[str, list] = {}
    sel = np.flatnonzero((scene.ann_frame > frame) & (scene.ann_frame <= frame + steps))
    order = sel[np.argsort(scene.ann_frame[sel], kind="stable")]
    for a in order:
        out.setdefault(scene.instance_tokens[int(scene.ann_inst[a])], []).append(scene.ann_xyz[a, :2])
    return {k: np.asarray(v) for k, v in out.items()}
