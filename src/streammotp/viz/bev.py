"""Bird's-eye-view figures in the style of the paper's qualitative figure, sized for a paper.

Per keyframe, in metres relative to the ego vehicle (at the centre, global axes directions): GT boxes
(thin, light grey), detections (black crosses), tracked boxes coloured by tracking id with their
history (past centres of the same id, cut where it jumps farther than a vehicle can move), the K
predicted modes of each agent (thin, translucent grey, under the rest), its most probable mode (blue,
with a dot at its end) and the GT future of the GT instance it matches (red, dashed; same class,
nearest centre within 2 m, as the prediction scoring matches). Track colours leave out the red, blue,
grey and black that carry these meanings. The legend, under the axes, lists only what was drawn.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from streammotp.data.tables import SceneGT
from streammotp.viz.inputs import FrameBoxes, FramePredictions, gt_boxes, gt_future

MATCH_RADIUS_M = 2.0
MAX_HISTORY_SPEED_MPS = 40.0  # a tail step faster than this is an id switch, not motion: the tail starts after it
PAPER_WIDTHS_IN = {"one": 3.5, "two": 7.16}  # one column / two columns of a two-column paper
FORMATS = ("png", "pdf", "svg")
FONT_PT = 7.0
TITLE_PT = 8.0

GT_GREY = "0.72"
MODE_GREY = "0.5"
BEST_BLUE = "tab:blue"
FUTURE_RED = "tab:red"
BLACK = "k"
MEANING_COLOURS = (GT_GREY, MODE_GREY, BEST_BLUE, FUTURE_RED, BLACK)
# tab10 without its blue, red, grey (the meanings above) and cyan (too near the blue at 7 pt lines)
TRACK_COLOURS = ("tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


@dataclass(frozen=True)
class BevStyle:
    """What to draw and how large; every field a user may want to change per call."""

    view_m: float = 40.0  # half-width of the square view around the ego pose
    history_frames: int = 6  # past keyframes of each track drawn as its tail
    show_gt_boxes: bool = True
    dpi: int = 300  # of the PNG (and GIF); PDF and SVG are vector
    width_in: float = PAPER_WIDTHS_IN["one"]


def paper_width(value: str | float) -> float:
    """Figure width in inches from ``one`` (3.5 in), ``two`` (7.16 in) or a number of inches."""
    if str(value) in PAPER_WIDTHS_IN:
        return PAPER_WIDTHS_IN[str(value)]
    try:
        width = float(value)
    except ValueError:
        width = 0.0
    if not 0 < width <= 50:
        raise ValueError(f"figure width {value!r}: give one (3.5 in), two (7.16 in) or inches (0-50]")
    return width


def parse_formats(spec: str) -> tuple[str, ...]:
    """``"png,pdf"`` -> ("png", "pdf"); refuses an empty list or a type not in :data:`FORMATS`."""
    formats = tuple(f.strip().lower() for f in spec.split(",") if f.strip())
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise ValueError(f"figure formats {spec!r}: choose among {', '.join(FORMATS)}")
    return formats


def track_colour(track_id: str):
    """A colour per tracking id, stable across frames and runs, never one of :data:`MEANING_COLOURS`."""
    return TRACK_COLOURS[zlib.crc32(track_id.encode()) % len(TRACK_COLOURS)]


def _corners(xy: np.ndarray, wl: np.ndarray, yaw: float) -> np.ndarray:
    """Box footprint [5, 2] (closed): length along the heading, width across."""
    w, l = wl
    local = np.array([[l / 2, w / 2], [l / 2, -w / 2], [-l / 2, -w / 2], [-l / 2, w / 2], [l / 2, w / 2]])
    c, s = np.cos(yaw), np.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + xy


def _box_segments(xy, wlh, yaw) -> list[np.ndarray]:
    """A box as line segments: its closed outline and a tick from its centre to its front."""
    pts = _corners(np.asarray(xy[:2]), np.asarray(wlh[:2]), float(yaw))
    return [pts, np.array([xy[:2], (pts[0] + pts[1]) / 2])]


def _draw_box(ax, xy, wlh, yaw, **kw) -> None:
    outline, tick = _box_segments(xy, wlh, yaw)
    line = np.concatenate([outline, [[np.nan, np.nan]], tick])
    ax.plot(line[:, 0], line[:, 1], **kw)


def _draw_lines(ax, segments: list[np.ndarray], **kw) -> None:
    """Many polylines of one style as one artist (fast to draw and small in PDF / SVG)."""
    from matplotlib.collections import LineCollection

    if segments:
        ax.add_collection(LineCollection(segments, **kw), autolim=False)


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


def _tail(points: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """The (time s, xy) points of one id up to now, kept back to the last step no vehicle could make."""
    start = 0
    for i in range(1, len(points)):
        (t0, a), (t1, b) = points[i - 1], points[i]
        if np.hypot(*(b - a)) > MAX_HISTORY_SPEED_MPS * max(t1 - t0, 1e-3):
            start = i
    return np.asarray([p for _, p in points[start:]])


def draw_frame(ax, scene: SceneGT, frame: int, tracks: dict[str, FrameBoxes] | None = None,
               predictions: dict[str, FramePredictions] | None = None,
               detections: dict[str, FrameBoxes] | None = None, style: BevStyle = BevStyle(),
               title: str | None = None) -> dict[str, int]:
    """Draw keyframe ``frame`` of ``scene`` on a matplotlib axis, in metres relative to the ego; returns
    counts of what was drawn. Artists carry a ``gid`` naming their role (``track``, ``mode``, ...)."""
    if not 0 <= frame < scene.num_frames:
        raise ValueError(f"frame {frame} out of range: scene {scene.name} has {scene.num_frames} keyframes")
    token = scene.sample_tokens[frame]
    ego = scene.ego[frame]
    origin = ego[:2]
    seconds = (scene.timestamps_us - scene.timestamps_us[0]) / 1e6
    counts = {"gt": 0, "detections": 0, "tracks": 0, "histories": 0, "agents": 0, "modes": 0, "gt_futures": 0}
    gt = gt_boxes(scene, frame)
    if style.show_gt_boxes:
        segments = [seg for i in range(len(gt.ids))
                    for seg in _box_segments(gt.xyz[i, :2] - origin, gt.wlh[i], gt.yaw[i])]
        _draw_lines(ax, segments, colors=GT_GREY, linewidths=0.5, zorder=1, gid="gt")
        counts["gt"] = len(gt.ids)
    if detections is not None and token in detections and len(detections[token].ids):
        d = detections[token]
        ax.scatter(d.xyz[:, 0] - origin[0], d.xyz[:, 1] - origin[1], marker="x", s=6, c=BLACK, lw=0.5, zorder=3,
                   gid="detection")
        counts["detections"] = len(d.ids)
    if tracks is not None and token in tracks:
        cur = tracks[token]
        past = [(f, tracks.get(scene.sample_tokens[f])) for f in range(max(0, frame - style.history_frames), frame)]
        for i, tid in enumerate(cur.ids):
            colour = track_colour(tid)
            points = [(seconds[f], b.xyz[b.ids.index(tid), :2]) for f, b in past if b is not None and tid in b.ids]
            tail = _tail([*points, (seconds[frame], cur.xyz[i, :2])]) - origin
            if len(tail) > 1:
                ax.plot(tail[:, 0], tail[:, 1], "-", color=colour, lw=0.8, marker="o", ms=1.5, zorder=4, gid="history")
                counts["histories"] += 1
            _draw_box(ax, cur.xyz[i, :2] - origin, cur.wlh[i], cur.yaw[i], color=colour, lw=1.0, zorder=5, gid="track")
        counts["tracks"] = len(cur.ids)
    if predictions is not None and token in predictions and len(predictions[token].ids):
        p = predictions[token]
        steps = p.modes.shape[2]
        futures = gt_future(scene, frame, steps)
        modes, best_modes, gt_futures = [], [], []
        for i, inst in enumerate(_match_gt(p.xy, p.name, gt)):
            paths = np.concatenate([np.broadcast_to(p.xy[i], (p.modes.shape[1], 1, 2)), p.modes[i]], axis=1) - origin
            best = int(np.argmax(p.probs[i]))
            modes += [m for k, m in enumerate(paths) if k != best]
            best_modes.append(paths[best])
            if inst is not None and inst in futures:
                gt_futures.append(np.concatenate([gt.xyz[gt.ids.index(inst), :2][None], futures[inst]]) - origin)
        _draw_lines(ax, modes, colors=MODE_GREY, linewidths=0.4, alpha=0.45, zorder=6, gid="mode")
        _draw_lines(ax, best_modes, colors=BEST_BLUE, linewidths=1.1, zorder=7, gid="best_mode")
        ends = np.array([b[-1] for b in best_modes])
        ax.scatter(ends[:, 0], ends[:, 1], s=3, color=BEST_BLUE, lw=0, zorder=7, gid="best_mode")
        _draw_lines(ax, gt_futures, colors=FUTURE_RED, linewidths=0.9, linestyles="--", zorder=8, gid="gt_future")
        counts.update(gt_futures=len(gt_futures), agents=len(p.ids), modes=len(modes))
    _draw_box(ax, np.zeros(2), [1.9, 4.6], ego[2], color=BLACK, lw=1.5, zorder=9, gid="ego")
    ax.set_xlim(-style.view_m, style.view_m)
    ax.set_ylim(-style.view_m, style.view_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x from ego [m]", fontsize=FONT_PT)
    ax.set_ylabel("y from ego [m]", fontsize=FONT_PT)
    ax.tick_params(labelsize=FONT_PT, width=0.5, length=2)
    ax.set_title(title or f"{scene.name}  frame {frame}  t={seconds[frame]:.1f} s", fontsize=TITLE_PT)
    return counts


def legend_handles(counts: dict[str, int]) -> list:
    """One legend entry per kind of thing :func:`draw_frame` drew (its counts), the ego always."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    entries = [("gt", Patch(facecolor="none", edgecolor=GT_GREY, lw=0.5, label="GT boxes")),
               ("detections", Line2D([], [], color=BLACK, marker="x", ms=3, ls="", label="detections")),
               ("tracks", Patch(facecolor="none", edgecolor=TRACK_COLOURS[0], lw=1.0, label="tracks (colour = id)")),
               ("histories", Line2D([], [], color=TRACK_COLOURS[1], lw=0.8, marker="o", ms=1.5, label="track history")),
               ("modes", Line2D([], [], color=MODE_GREY, lw=0.6, alpha=0.6, label="other predicted modes")),
               ("agents", Line2D([], [], color=BEST_BLUE, lw=1.1, marker="o", ms=2, label="most probable mode")),
               ("gt_futures", Line2D([], [], color=FUTURE_RED, ls="--", lw=0.9, label="GT future"))]
    ego = Patch(facecolor="none", edgecolor=BLACK, lw=1.5, label="ego")
    return [h for key, h in entries if counts.get(key, 0) > 0] + [ego]


def render_frame(scene: SceneGT, frame: int, *, tracks=None, predictions=None, detections=None,
                 style: BevStyle = BevStyle(), title: str | None = None):
    """A new matplotlib Figure (Agg canvas, no display needed) with one frame drawn, the legend below it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(style.width_in, style.width_in), dpi=style.dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    counts = draw_frame(ax, scene, frame, tracks, predictions, detections, style, title)
    handles = legend_handles(counts)
    ncols = max(1, min(len(handles), int(style.width_in // 1.2)))
    rows = -(-len(handles) // ncols)
    fig.set_size_inches(style.width_in, style.width_in + 0.1 + 0.17 * rows)  # square axes, title and legend
    fig.legend(handles=handles, loc="outside lower center", ncols=ncols, fontsize=FONT_PT, frameon=False,
               handlelength=1.8, columnspacing=1.0)
    return fig


def save(fig, stem: str | Path, formats: tuple[str, ...] = FORMATS) -> list[Path]:
    """Write ``<stem>.<format>`` per format (PNG at the figure's dpi; PDF and SVG with real fonts)."""
    import matplotlib

    paths = []
    with matplotlib.rc_context({"pdf.fonttype": 42, "svg.fonttype": "none"}):
        for fmt in formats:
            path = Path(f"{stem}.{fmt}")
            fig.savefig(path, format=fmt)
            paths.append(path)
    return paths


def frame_image(fig):
    """The figure as a PIL RGB image (at its dpi), e.g. a GIF frame."""
    from PIL import Image

    fig.canvas.draw()
    return Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])


def save_gif(images: list, path, fps: float = 2.0) -> int:
    """An animated GIF of :func:`frame_image` images (keyframes come at 2 Hz: fps=2 is real time); returns
    frames written."""
    if not images:
        raise ValueError("no frames to write")
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return len(images)
