"""``motp-data info``: what the reader sees in a nuScenes-format dataroot (and a detection file)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from streammotp.nusc.classes import TRACKING_CLASSES

from .detections import read_detections
from .frames import associate
from .splits import applicable_splits
from .tables import read_dataroot


def summarize(dataroot: str | Path, version: str, detections: str | Path | None = None,
              splits_file: str | Path | None = None) -> dict[str, Any]:
    """Counts over every scene of ``<dataroot>/<version>``: scenes, keyframes, annotations per
    tracking class, splits (scenes and keyframes present; custom ones from ``splits_file`` when given),
    and with ``detections`` the kept and GT-matched detections per class plus the reader's drop counters."""
    root = read_dataroot(dataroot, version)
    frames_of = {s.name: s.num_frames for s in root.scenes}
    out: dict[str, Any] = {
        "scenes": len(root.scenes),
        "samples": sum(frames_of.values()),
        "annotations": dict(root.annotations_per_class),
        "other_annotations": root.other_annotations,
        "splits": {},
    }
    for name, scenes in applicable_splits(dataroot, version, splits_file).items():
        present = [s for s in scenes if s in frames_of]
        if present:
            out["splits"][name] = {"scenes": len(present), "samples": sum(frames_of[s] for s in present),
                                   "listed": len(scenes)}
    if detections is not None:
        tokens = [t for s in root.scenes for t in s.sample_tokens]
        dets, counters = read_detections(detections, tokens)
        kept: Counter[int] = Counter()
        matched: Counter[int] = Counter()
        for scene in root.scenes:
            for t, tok in enumerate(scene.sample_tokens):
                d = dets[tok]
                rows = scene.ann_frame == t
                m = associate(d, scene.ann_xyz[rows, :2], scene.instance_cls[scene.ann_inst[rows]])
                kept.update(d.cls.tolist())
                matched.update(d.cls[m >= 0].tolist())
        out["detections"] = {
            "per_class": {c: {"kept": kept.get(i, 0), "matched": matched.get(i, 0)}
                          for i, c in enumerate(TRACKING_CLASSES)},
            "counters": counters.as_dict(),
        }
    return out


def format_text(summary: dict[str, Any], dataroot: str | Path, version: str) -> str:
    lines = [f"dataroot {dataroot}  version {version}",
             f"scenes {summary['scenes']}  keyframes {summary['samples']}", "", "split          scenes  keyframes"]
    for name, s in summary["splits"].items():
        note = f"  ({s['listed'] - s['scenes']} listed scenes absent)" if s["listed"] != s["scenes"] else ""
        lines.append(f"{name:<14} {s['scenes']:>6}  {s['samples']:>9}{note}")
    lines += ["", "class        annotations" + ("  detections  matched" if "detections" in summary else "")]
    for c in TRACKING_CLASSES:
        row = f"{c:<12} {summary['annotations'][c]:>11}"
        if "detections" in summary:
            d = summary["detections"]["per_class"][c]
            row += f"  {d['kept']:>10}  {d['matched']:>7}"
        lines.append(row)
    lines.append(f"(other categories: {summary['other_annotations']} annotations, not tracked)")
    if "detections" in summary:
        lines.append("detection reader: " + ", ".join(f"{k} {v}" for k, v in summary["detections"]["counters"].items()))
    return "\n".join(lines)
