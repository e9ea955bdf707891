"""Bird's-eye-view figures in the style of the paper's qualitative figure.

Per keyframe, around the ego vehicle: GT boxes (thin, light), detections (black crosses), tracked
boxes coloured by tracking id with their history (past centres of the same id), the K predicted
modes of each agent (grey), its most probable mode (blue) and the GT future of the GT instance it
matches (red; same class, nearest centre within 2 m, as the prediction scoring matches).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from streammotp.data.tables import SceneGT
from streammotp.viz.inputs import FrameBoxes, FramePredictions, gt_boxes, gt_future

MATCH_RADIUS_M = 2.0


@dataclass(frozen=True)
class BevStyle:
    """What to draw and how far; every field a user may want to change per call."""

    view_m: float = 40.0  # half-width of the square view around the ego pose
    history_frames: int = 6  # past keyframes of each track drawn as its tail
    show_gt_boxes: bool = True
    dpi: int = 110
    size_in: float = 6.0


def _id_colour(track_id: str):
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    return cmap((zlib.crc32(track_id.encode()) % 20) / 19.0)


def _corners(xy: np.ndarray, wl: np.ndarray, yaw: float) -> np.ndarray:
    """Box footprint [5, 2] (closed): length along the heading, width across."""
    w, l = wl
    local = np.array([[l / 2, w / 2], [l / 2, -w / 2], [-l / 2, -w / 2], [-l / 2, w / 2], [l / 2, w / 2]])
    c, s = np.cos(yaw), np.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + xy


def _draw_box(ax, xy, wlh, yaw, **kw) -> None:
    pts = _corners(np.asarray(xy[:2]), np.asarray(wlh[:2]), float(yaw))
    ax.plot(pts[:, 0], pts[:, 1], **kw)
    front = (pts[0] + pts[1]) / 2
    ax.plot([xy[0], front[0]], [xy[1], front[1]], **kw)


def _match_gt(pred_xy: np.ndarray, pred_name: list[str], gt: FrameBoxes) -> list[str | None]:
    """GT instance token per predicted agent: nearest unmatched GT of its class within 2 m."""
    taken: set[int] = set()
    out: list[str | None] = []
    for xy, name in zip(pred_xy, pred_name):
        best, best_d = None, MATCH_RADIUS_M
        for j in range(len(gt.ids)):
            if j in taken or gt.name[j] != name:
                continue
            d = float(np.hypot(*(gt.xyz[j, :2] - xy)))
            if d < best_d:
                best, best_d = j, d
        if best is not None:
            taken.add(best)
        out.append(gt.ids[best] if best is not None else None)
    return out


def draw_frame(ax, scene: SceneGT, frame: int, tracks: dict[str, FrameBoxes] | None = None,
               predictions: dict[str, FramePredictions] | None = None,
               detections: dict[str, FrameBoxes] | None = None, style: BevStyle = BevStyle(),
               title: str | None = None) -> dict[str, int]:
    """Draw keyframe ``frame`` of ``scene`` on a matplotlib axis; returns counts of what was drawn."""
    if not 0 <= frame < scene.num_frames:
        raise ValueError(f"frame {frame} out of range: scene {scene.name} has {scene.num_frames} keyframes")
    token = scene.sample_tokens[frame]
    ego = scene.ego[frame]
    counts = {"gt": 0, "detections": 0, "tracks": 0, "agents": 0, "gt_futures": 0}
    gt = gt_boxes(scene, frame)
    if style.show_gt_boxes:
        for i in range(len(gt.ids)):
            _draw_box(ax, gt.xyz[i], gt.wlh[i], gt.yaw[i], color="0.75", lw=0.6, zorder=1)
        counts["gt"] = len(gt.ids)
    if detections is not None and token in detections:
        d = detections[token]
        ax.scatter(d.xyz[:, 0], d.xyz[:, 1], marker="x", s=12, c="k", lw=0.7, zorder=3)
        counts["detections"] = len(d.ids)
    if tracks is not None and token in tracks:
        cur = tracks[token]
        past = [tracks.get(scene.sample_tokens[f]) for f in range(max(0, frame - style.history_frames), frame)]
        for i, tid in enumerate(cur.ids):
            colour = _id_colour(tid)
            tail = [b.xyz[b.ids.index(tid), :2] for b in past if b is not None and tid in b.ids]
            tail.append(cur.xyz[i, :2])
            tail = np.asarray(tail)
            if len(tail) > 1:
                ax.plot(tail[:, 0], tail[:, 1], "-", color=colour, lw=1.4, zorder=4)
                ax.scatter(tail[:-1, 0], tail[:-1, 1], s=5, color=colour, zorder=4)
            _draw_box(ax, cur.xyz[i], cur.wlh[i], cur.yaw[i], color=colour, lw=1.6, zorder=5)
        counts["tracks"] = len(cur.ids)
    if predictions is not None and token in predictions and len(predictions[token].ids):
        p = predictions[token]
        steps = p.modes.shape[2]
        futures = gt_future(scene, frame, steps)
        for i, inst in enumerate(_match_gt(p.xy, p.name, gt)):
            start = p.xy[i][None]
            for k in range(p.modes.shape[1]):
                m = np.concatenate([start, p.modes[i, k]])
                ax.plot(m[:, 0], m[:, 1], "-", color="0.55", lw=0.8, alpha=0.8, zorder=6)
            b = np.concatenate([start, p.modes[i, int(np.argmax(p.probs[i]))]])
            ax.plot(b[:, 0], b[:, 1], "-", color="tab:blue", lw=1.8, zorder=7)
            if inst is not None and inst in futures:
                g = np.concatenate([gt.xyz[gt.ids.index(inst), :2][None], futures[inst]])
                ax.plot(g[:, 0], g[:, 1], "--", color="tab:red", lw=1.5, zorder=8)
                counts["gt_futures"] += 1
        counts["agents"] = len(p.ids)
    _draw_box(ax, [ego[0], ego[1]], [1.9, 4.6], ego[2], color="k", lw=2.4, zorder=9)
    ax.set_xlim(ego[0] - style.view_m, ego[0] + style.view_m)
    ax.set_ylim(ego[1] - style.view_m, ego[1] + style.view_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (global)")
    ax.set_ylabel("y [m] (global)")
    t = (scene.timestamps_us[frame] - scene.timestamps_us[0]) / 1e6
    ax.set_title(title or f"{scene.name}  frame {frame}  t={t:.1f}s", fontsize=9)
    return counts


def legend(ax) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="0.75", lw=0.8, label="GT boxes"),
               Line2D([], [], color="k", marker="x", ls="", label="detections"),
               Line2D([], [], color="tab:purple", lw=1.6, label="tracks (colour = id) + history"),
               Line2D([], [], color="0.55", lw=0.8, label="predicted modes"),
               Line2D([], [], color="tab:blue", lw=1.8, label="most probable mode"),
               Line2D([], [], color="tab:red", ls="--", lw=1.5, label="GT future"),
               Line2D([], [], color="k", lw=2.4, label="ego")]
    ax.legend(handles=handles, loc="upper right", fontsize=6, framealpha=0.8)


def render_frame(scene: SceneGT, frame: int, *, tracks=None, predictions=None, detections=None,
                 style: BevStyle = BevStyle(), title: str | None = None):
    """A new matplotlib Figure (Agg canvas, no display needed) with one frame drawn."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(style.size_in, style.size_in), dpi=style.dpi)
    ax = fig.add_subplot(1, 1, 1)
    draw_frame(ax, scene, frame, tracks, predictions, detections, style, title)
    legend(ax)
    fig.tight_layout()
    return fig


def save_png(fig, path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.savefig(path)


def save_gif(scene: SceneGT, frames: list[int], path, *, tracks=None, predictions=None, detections=None,
             style: BevStyle = BevStyle(), fps: float = 2.0) -> int:
    """An animated GIF over ``frames`` (keyframes come at 2 Hz: fps=2 is real time); returns frames written."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    images = []
    for f in frames:
        fig = render_frame(scene, f, tracks=tracks, predictions=predictions, detections=detections, style=style)
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3]))
    if not images:
        raise ValueError("no frames to write")
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return len(images)
