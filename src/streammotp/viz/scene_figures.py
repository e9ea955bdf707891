"""Render chosen frames of one scene from files (used by ``motp-viz`` and by evaluation)."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

from streammotp.data.tables import Dataroot, SceneGT, read_dataroot
from streammotp.viz import bev
from streammotp.viz.inputs import VizInputError, load_boxes, load_predictions, result_tokens


_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def file_stem(name: str) -> str:
    """A file name for a scene name from the tables: only letters, digits, '_', '-' and '.', no leading '.',
    so that a name like ``../../x`` or ``a/b`` cannot leave the output folder; a changed name gets a short
    hash of the original, so that two scenes never share a file."""
    clean = _UNSAFE.sub("_", name).lstrip(".")
    if clean == name:
        return name
    return f"{clean or 'scene'}-{hashlib.sha1(name.encode()).hexdigest()[:8]}"


def pick_scene(root: Dataroot, name: str | None, results: str | Path) -> SceneGT:
    """The named scene, or the first scene of the dataroot that the results file covers."""
    if name is not None:
        idx = root.scene_by_name()
        if name not in idx:
            raise VizInputError(f"scene {name!r} is not in {root.path}/{root.version} "
                                f"(it has {len(idx)} scenes, e.g. {sorted(idx)[:5]})")
        return root.scenes[idx[name]]
    tokens = result_tokens(results)
    for scene in root.scenes:
        if any(t in tokens for t in scene.sample_tokens):
            return scene
    raise VizInputError(f"{results}: covers no scene of {root.path}/{root.version}")


def parse_frames(spec: str | None, n: int) -> list[int]:
    """``"0,5,10"``, ``"3:12"`` (python slice, step allowed), ``"all"``; default: 3 frames spread over the scene."""
    if not spec:
        return sorted({0, n // 2, n - 1}) if n else []
    if spec == "all":
        return list(range(n))
    out: list[int] = []
    for part in spec.split(","):
        if ":" in part:
            bits = [int(b) if b else None for b in part.split(":")]
            out.extend(range(n)[slice(*bits)])
        else:
            f = int(part)
            if not -n <= f < n:
                raise VizInputError(f"frame {f} out of range: the scene has {n} keyframes")
            out.append(f % n)
    return out


def render_scene(dataroot: str | Path, version: str, results: str | Path, out_dir: str | Path, *,
                 predictions: str | Path | None = None, detections: str | Path | None = None,
                 scene: str | None = None, frames: str | None = None, gif: bool = False,
                 style: bev.BevStyle = bev.BevStyle(), formats: tuple[str, ...] = ("png",),
                 root: Dataroot | None = None) -> list[Path]:
    """Write ``<scene>_f<frame>.<format>`` per chosen frame and format (and ``<scene>.gif`` over them;
    ``<scene>`` is :func:`file_stem` of the name); returns the paths."""
    root = root or read_dataroot(dataroot, version)
    sc = pick_scene(root, scene, results)
    tracks = load_boxes(results, sc.sample_tokens, tracking=True)
    preds = load_predictions(predictions, sc.sample_tokens) if predictions else None
    dets = load_boxes(detections, sc.sample_tokens, tracking=False) if detections else None
    chosen = parse_frames(frames, sc.num_frames)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written, images = [], []
    stem = file_stem(sc.name)
    for f in chosen:
        fig = bev.render_frame(sc, f, tracks=tracks, predictions=preds, detections=dets, style=style)
        written += bev.save(fig, out / f"{stem}_f{f:03d}", formats)
        if gif:
            images.append(bev.frame_image(fig))
    if gif:
        path = out / f"{stem}.gif"
        bev.save_gif(images, path)
        written.append(path)
    return written


def log_figures(client, run_id: str, dataroot: str | Path, version: str, results: str | Path, *,
                predictions: str | Path | None = None, scenes: int = 2, frames_per_scene: int = 3,
                style: bev.BevStyle = bev.BevStyle(), formats: tuple[str, ...] = ("png",),
                artifact_path: str = "figures", work_dir: str | Path | None = None) -> list[str]:
    """For evaluation: render a few frames of the first ``scenes`` scenes covered by ``results`` and log
    them as artifacts of ``run_id`` under ``figures/``. Returns the artifact paths logged."""
    import tempfile

    root = read_dataroot(dataroot, version)
    tokens = result_tokens(results)
    covered = [s for s in root.scenes if any(t in tokens for t in s.sample_tokens)][:scenes]
    logged = []
    with tempfile.TemporaryDirectory(dir=work_dir) as tmp:
        for sc in covered:
            n = sc.num_frames
            picks = sorted({int(round(i * (n - 1) / max(frames_per_scene - 1, 1))) for i in range(frames_per_scene)})
            paths = render_scene(dataroot, version, results, tmp, predictions=predictions, scene=sc.name,
                                 frames=",".join(map(str, picks)), style=style, formats=formats, root=root)
            for p in paths:
                client.log_artifact(run_id, str(p), artifact_path)
                logged.append(f"{artifact_path}/{p.name}")
    return logged
