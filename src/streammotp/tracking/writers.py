"""Collect tracked boxes and their futures per sample; write the two result files.

`tracking_results.json`: the nuScenes tracking submission (every sample of the split present, at most
`max_boxes` per sample by descending tracking_score, tracking_name one of the 7 classes).
`predictions.json`: docs/design.md, "File formats" (global xy modes K x T x 2 and their probabilities).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from streammotp.atomic import write_json_atomic
from streammotp.nusc.classes import TRACKING_CLASSES
from streammotp.nusc.geometry import yaw_to_quaternion
from streammotp.tracking.boxes import TrackedBoxes
from streammotp.tracking.config import check_top_mode

TRACKING_FILE = "tracking_results.json"
PREDICTION_FILE = "predictions.json"


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def prediction_entry(tracking_id: str, tracking_name: str, score: float, xyz, modes: np.ndarray, probs) -> dict:
    """One ``predictions.json`` entry as motp-eval writes it: modes [K, T, 2] rounded to 1 mm, probabilities
    and score to 1e-5, translation to 0.1 mm."""
    return {
        "tracking_id": tracking_id,
        "tracking_name": tracking_name,
        "tracking_score": _r(score, 5),
        "translation": [_r(v) for v in xyz],
        "modes": np.round(modes, 3).tolist(),
        "probs": [_r(p, 5) for p in probs],
    }


def consensus_first(modes: np.ndarray, probs: np.ndarray) -> np.ndarray:
    """``probs [K]`` with the consensus mode of ``modes [K, T, 2]`` given the top probability.

    The consensus mode is the one of least expected ADE to the mixture itself (sum_j p_j ADE(k, j)):
    the Bayes decision under ADE loss when one trajectory must be chosen (minimum Bayes risk). Where a
    classifier spreads its mass over near-equal alternatives, its argmax is a coin toss between them and
    the consensus mode is the one in their middle. Its probability and the top one are swapped; the other
    modes, and the set of probabilities, are unchanged.
    """
    p = np.asarray(probs, dtype=np.float64)
    if p.size < 2:
        return np.asarray(probs)
    m = np.asarray(modes, dtype=np.float64)
    ade = np.linalg.norm(m[:, None] - m[None], axis=-1).mean(-1)  # [K, K]
    k, top = int(np.argmin(ade @ p)), int(np.argmax(p))
    out = np.array(probs, copy=True)
    out[[top, k]] = out[[k, top]]
    return out


class ResultsCollector:
    """Accumulates one split's results; ids are made unique per scene by a scene prefix. ``top_mode``:
    which mode a future's highest probability marks (what K = 1 metrics and a planner take):
    ``probability`` as predicted, ``consensus`` (:func:`consensus_first`)."""

    def __init__(self, horizon_steps: int, num_modes: int, dt: float = 0.5, max_boxes: int = 500,
                 method: str = "streammotp", top_mode: str = "probability"):
        check_top_mode(top_mode)
        self.top_mode = top_mode
        self.horizon_steps = horizon_steps
        self.num_modes = num_modes
        self.dt = dt
        self.max_boxes = max_boxes
        self.method = method
        self.tracking: dict[str, list[dict]] = {}
        self.predictions: dict[str, list[dict]] = {}
        self.capped_boxes = 0

    def add(self, sample_token: str, scene_key: str, boxes: TrackedBoxes, pred_mask: np.ndarray | None = None) -> None:
        """Add one frame's boxes (a sample is added once); ``pred_mask [n]`` picks whose futures are written."""
        if sample_token in self.tracking:
            raise ValueError(f"sample {sample_token} added twice")
        n = len(boxes)
        if n > self.max_boxes:
            keep = np.argsort(-boxes.score, kind="stable")[: self.max_boxes]
            self.capped_boxes += n - self.max_boxes
            keep = np.sort(keep)
            boxes = boxes.subset(keep)
            pred_mask = None if pred_mask is None else np.asarray(pred_mask)[keep]
            n = self.max_boxes
        quat = yaw_to_quaternion(boxes.yaw)
        trk, pred = [], []
        for i in range(n):
            c = int(boxes.cls[i])
            if not 0 <= c < len(TRACKING_CLASSES):
                raise ValueError(f"sample {sample_token}: class index {c} is not a tracking class")
            tid = f"{scene_key}_{int(boxes.track_id[i])}"
            vel = [float(v) if math.isfinite(float(v)) else 0.0 for v in boxes.vel[i][:2]]
            score = float(boxes.score[i])
            trk.append({
                "sample_token": sample_token,
                "translation": [_r(v) for v in boxes.xyz[i]],
                "size": [_r(v) for v in boxes.wlh[i]],
                "rotation": [_r(v, 6) for v in quat[i]],
                "velocity": [_r(v) for v in vel],
                "tracking_id": tid,
                "tracking_name": TRACKING_CLASSES[c],
                "tracking_score": _r(score, 5),
            })
            # futures are predicted for this frame's detected objects: a coasted box (slot -1) is tracking only
            if boxes.modes is not None and boxes.slot[i] >= 0 and (pred_mask is None or pred_mask[i]):
                modes = np.asarray(boxes.modes[i])[:, : self.horizon_steps]
                probs = consensus_first(modes, boxes.probs[i]) if self.top_mode == "consensus" else boxes.probs[i]
                pred.append(prediction_entry(tid, TRACKING_CLASSES[c], score, boxes.xyz[i], modes, probs))
        self.tracking[sample_token] = trk
        self.predictions[sample_token] = pred

    def ensure_samples(self, sample_tokens) -> None:
        """Give every sample of the split an entry (the devkit refuses missing samples)."""
        for s in sample_tokens:
            self.tracking.setdefault(s, [])
            self.predictions.setdefault(s, [])

    def tracking_json(self) -> dict:
        return {"meta": {"use_camera": False, "use_lidar": True, "use_radar": False, "use_map": False,
                         "use_external": False, "method": self.method},
                "results": self.tracking}

    def prediction_json(self) -> dict:
        return {"meta": {"dt": self.dt, "horizon": self.horizon_steps, "k": self.num_modes,
                         "method": self.method},
                "results": self.predictions}

    @property
    def num_boxes(self) -> int:
        return sum(len(v) for v in self.tracking.values())

    def write(self, out_dir: str | Path) -> tuple[Path, Path]:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        return (write_json_atomic(out / TRACKING_FILE, self.tracking_json(), allow_nan=False),
                write_json_atomic(out / PREDICTION_FILE, self.prediction_json(), allow_nan=False))


