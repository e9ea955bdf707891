"""How real a dataroot and its detections look, measured against real data (docs/realism.md).

Motion and density: per tracking class, speed, acceleration and yaw rate (from consecutive keyframe
annotations), objects per keyframe inside the evaluation range (50 m for vehicles, 40 m for
pedestrians and cycles), and track lengths; for two dataroots side by side (``--detections`` adds a
few figures of each synthetic detection file against its own GT):

    python -m streammotp.world.realism --synth DIR --real /work/shared/data/nuscenes-mini-keyframes

Detectors: a detector profile applied to the GT of a real dataroot (``motp-data detect``'s code),
judged against a real detector's file on the same GT and samples, figure by figure with pass / fail
(:mod:`streammotp.world.compare`); exit 0 when every judged figure passes, 1 otherwise, 2 on bad input:

    python -m streammotp.world.realism --real-detections DATAROOT/detections/megvii_mini_train.json \
        --profile megvii [--json OUT] [--fit-visible]

Reads the JSON tables directly (no devkit load), so it works on any nuScenes-format dataroot.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from streammotp.data.detections import read_detections
from streammotp.data.errors import DataError
from streammotp.data.tables import Dataroot, read_dataroot
from streammotp.nusc.classes import TRACKING_CLASS_RANGE_M, TRACKING_CLASSES, category_to_tracking_name
from streammotp.nusc.geometry import quaternion_to_yaw, wrap_angle
from streammotp.nusc.jsonfile import load_json
from streammotp.world import compare
from streammotp.world.detect import DatarootGT, detect_dataroot, load_profile, read_frames, resolve_points
from streammotp.world.detections import write_detections
from streammotp.world.profile import DetectorProfile

MAX_GAP_S = 1.5
"""Consecutive annotations further apart than this are not differenced."""


def find_version(dataroot: Path) -> str:
    found = sorted(p.name for p in Path(dataroot).iterdir() if p.is_dir() and p.name.startswith("v1.0-"))
    if len(found) != 1:
        raise ValueError(f"{dataroot}: expected exactly one v1.0-* table folder, found {found}; pass the version")
    return found[0]


def _load(dataroot: Path, version: str, table: str) -> list[dict]:
    path = Path(dataroot) / version / f"{table}.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: table {table!r} is missing")
    return json.loads(path.read_text())


def _pct(x: list[float] | np.ndarray) -> dict[str, float]:
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return {"n": 0, "mean": float("nan"), "p50": float("nan"), "p90": float("nan"), "p99": float("nan")}
    return {"n": int(a.size), "mean": float(a.mean()), "p50": float(np.percentile(a, 50)),
            "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99))}


def measure(dataroot: Path, version: str | None = None) -> dict[str, dict]:
    """Per-class statistics of one dataroot: ``{class: {speed, accel, yaw_rate, moving_frac,
    per_frame, per_frame_visible, track_len}}``."""
    dataroot = Path(dataroot)
    version = version or find_version(dataroot)
    cats = {c["token"]: c["name"] for c in _load(dataroot, version, "category")}
    inst_cls = {i["token"]: category_to_tracking_name(cats[i["category_token"]]) for i in _load(dataroot, version, "instance")}
    samples = {s["token"]: s for s in _load(dataroot, version, "sample")}
    poses = {p["token"]: p for p in _load(dataroot, version, "ego_pose")}
    ego = {}
    for sd in _load(dataroot, version, "sample_data"):
        if sd["is_key_frame"] and sd["sample_token"] in samples and sd["filename"].split("/")[1:2] in (["LIDAR_TOP"], []):
            ego[sd["sample_token"]] = poses[sd["ego_pose_token"]]["translation"][:2]
    tracks: dict[str, list] = defaultdict(list)
    in_range = {c: defaultdict(int) for c in TRACKING_CLASSES}
    visible = {c: defaultdict(int) for c in TRACKING_CLASSES}
    anns = [a for a in _load(dataroot, version, "sample_annotation") if inst_cls.get(a["instance_token"])]
    yaws = quaternion_to_yaw(np.asarray([a["rotation"] for a in anns], dtype=np.float64).reshape(-1, 4)).tolist()
    for a, yaw in zip(anns, yaws):
        cls = inst_cls[a["instance_token"]]
        st = a["sample_token"]
        t = samples[st]["timestamp"] / 1e6
        x, y = a["translation"][:2]
        tracks[a["instance_token"]].append((t, x, y, yaw))
        if st in ego and np.hypot(x - ego[st][0], y - ego[st][1]) < TRACKING_CLASS_RANGE_M[cls]:
            in_range[cls][st] += 1
            if a["num_lidar_pts"] + a["num_radar_pts"] > 0:
                visible[cls][st] += 1
    out: dict[str, dict] = {}
    per = {c: {"speed": [], "accel": [], "yaw_rate": [], "track_len": []} for c in TRACKING_CLASSES}
    for inst, rows in tracks.items():
        cls = inst_cls[inst]
        r = np.asarray(sorted(rows))
        per[cls]["track_len"].append(len(r))
        if len(r) < 2:
            continue
        dt = np.diff(r[:, 0])
        ok = (dt > 0) & (dt <= MAX_GAP_S)
        v = np.hypot(np.diff(r[:, 1]), np.diff(r[:, 2])) / np.where(dt > 0, dt, np.nan)
        w = np.abs(wrap_angle(np.diff(r[:, 3]))) / np.where(dt > 0, dt, np.nan)
        per[cls]["speed"].extend(v[ok])
        moving = ok & (v > 0.5)
        per[cls]["yaw_rate"].extend(w[moving])
        if len(r) >= 3:
            tm = 0.5 * (r[1:, 0] + r[:-1, 0])
            dtm = np.diff(tm)
            okm = ok[1:] & ok[:-1]
            acc = np.abs(np.diff(v)) / np.where(dtm > 0, dtm, np.nan)
            per[cls]["accel"].extend(acc[okm])
    n_frames = len(samples)
    for c in TRACKING_CLASSES:
        counts = np.asarray([in_range[c].get(s, 0) for s in samples], dtype=np.float64)
        vis = np.asarray([visible[c].get(s, 0) for s in samples], dtype=np.float64)
        sp = np.asarray(per[c]["speed"])
        out[c] = {
            "speed": _pct(sp), "accel": _pct(per[c]["accel"]), "yaw_rate": _pct(per[c]["yaw_rate"]),
            "moving_frac": float((sp > 0.5).mean()) if sp.size else float("nan"),
            "per_frame": float(counts.mean()) if n_frames else 0.0,
            "per_frame_visible": float(vis.mean()) if n_frames else 0.0,
            "track_len": _pct(per[c]["track_len"]),
        }
    ego_v, ego_acc = [], []
    by_scene: dict[str, list] = defaultdict(list)
    for s in samples.values():
        if s["token"] in ego:
            by_scene[s["scene_token"]].append((s["timestamp"] / 1e6, *ego[s["token"]]))
    for rows in by_scene.values():
        r = np.asarray(sorted(rows))
        if len(r) < 3:
            continue
        dt = np.diff(r[:, 0])
        v = np.hypot(np.diff(r[:, 1]), np.diff(r[:, 2])) / dt
        ego_v.extend(v)
        ego_acc.extend(np.abs(np.diff(v)) / np.diff(0.5 * (r[1:, 0] + r[:-1, 0])))
    ego_v = np.asarray(ego_v)
    out["ego"] = {"speed": _pct(ego_v), "accel": _pct(ego_acc), "yaw_rate": _pct([]),
                  "moving_frac": float((ego_v > 0.5).mean()) if ego_v.size else float("nan"),
                  "per_frame": float("nan"), "per_frame_visible": float("nan"), "track_len": _pct([])}
    out["_meta"] = {"dataroot": str(dataroot), "version": version, "samples": n_frames,
                    "scenes": len(_load(dataroot, version, "scene"))}
    return out


COLUMNS = (
    ("moving %", lambda s: 100 * s["moving_frac"], "{:.0f}"),
    ("speed mean", lambda s: s["speed"]["mean"], "{:.2f}"),
    ("speed p90", lambda s: s["speed"]["p90"], "{:.2f}"),
    ("accel p50", lambda s: s["accel"]["p50"], "{:.2f}"),
    ("accel p90", lambda s: s["accel"]["p90"], "{:.2f}"),
    ("yaw rate p50", lambda s: s["yaw_rate"]["p50"], "{:.3f}"),
    ("yaw rate p90", lambda s: s["yaw_rate"]["p90"], "{:.3f}"),
    ("per frame", lambda s: s["per_frame"], "{:.2f}"),
    ("visible/frame", lambda s: s["per_frame_visible"], "{:.2f}"),
    ("track len", lambda s: s["track_len"]["mean"], "{:.1f}"),
)


def table(stats: dict[str, dict[str, dict]]) -> str:
    """A Markdown table: one row per (class, dataroot)."""
    names = list(stats)
    head = "| class | data | " + " | ".join(c[0] for c in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for c in (*TRACKING_CLASSES, "ego"):
        for n in names:
            s = stats[n][c]
            cells = []
            for _, get, fmt in COLUMNS:
                v = get(s)
                cells.append("-" if v != v else fmt.format(v))
            lines.append(f"| {c} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def detector_quality(dataroot: Path, detections: Path, version: str | None = None) -> dict:
    """A few figures of a detection JSON against the GT of its dataroot (the devkit-style matching
    of :mod:`streammotp.world.compare`: tracking classes, class range, GT with points): boxes per
    sample, recall, centre error and heading flips of true positives, false positives per sample (all
    and over score 0.3) and median scores."""
    version = version or find_version(Path(dataroot))
    root = read_dataroot(dataroot, version)
    tokens = [t for s in root.scenes for t in s.sample_tokens]
    m = compare.match(root, read_detections(detections, tokens)[0], tokens)
    a, ns = m.arrays(), max(m.samples, 1)
    return {"boxes_per_sample": float(m.boxes_per_class.sum()) / ns,
            "recall": float(a["gt_hit"].mean()) if a["gt_hit"].size else float("nan"),
            "centre_err_p50": _pct(a["tp_centre"])["p50"], "centre_err_p90": _pct(a["tp_centre"])["p90"],
            "yaw_flip_frac": float(np.mean(a["tp_yaw"] > np.pi / 2)) if a["tp_yaw"].size else float("nan"),
            "fp_per_sample": len(a["fp_score"]) / ns, "fp_over_0.3_per_sample": float(np.sum(a["fp_score"] > 0.3)) / ns,
            "tp_score_p50": _pct(a["tp_score"])["p50"], "fp_score_p50": _pct(a["fp_score"])["p50"]}


def _read_alignment(path: Path, real_file: Path) -> set[str]:
    """Samples whose frame correction was fitted, from ``alignment.json`` (``{file name: {sample: {"fitted"}}}``)."""
    data = load_json(path, DataError, "alignment file not found")
    entry = data.get(real_file.name) if isinstance(data, dict) else None
    if not isinstance(entry, dict):
        raise DataError(f"{path}: no entry {real_file.name!r} (the reference file's name)")
    try:
        return {tok for tok, rec in entry.items() if rec["fitted"]}
    except (KeyError, TypeError):
        raise DataError(f"{path}: entry {real_file.name!r}: every sample needs a 'fitted' field") from None


@dataclass
class Reference:
    """A reference detection file matched against a dataroot's GT, on the samples it covers."""

    path: Path
    root: Dataroot
    tokens: list[str]              # every keyframe of the dataroot
    samples: list[str]             # the keyframes the reference covers, in dataroot order
    centre_samples: set[str] | None
    matched: compare.Matched


def load_reference(dataroot: Path, version: str, real_detections: Path, alignment: Path | None = None) -> Reference:
    """Read the GT and the reference file; centre errors only on ``alignment``'s fitted samples."""
    root = read_dataroot(dataroot, version)
    tokens = [t for s in root.scenes for t in s.sample_tokens]
    raw = load_json(real_detections, DataError, "detection file not found")
    if not isinstance(raw, dict) or not isinstance(raw.get("results"), dict):
        raise DataError(f"{real_detections}: expected an object with a 'results' object (nuScenes submission format)")
    dets, _ = read_detections(real_detections, tokens)
    samples = [t for t in tokens if t in raw["results"]]
    centre = None if alignment is None else _read_alignment(alignment, real_detections) & set(samples)
    return Reference(Path(real_detections), root, tokens, samples, centre, compare.match(root, dets, samples, centre))


def profile_detections(ref: Reference, gt: DatarootGT, name: str, profile: DetectorProfile, seed: int,
                       points_known: bool) -> dict[str, list[dict]]:
    """A profile applied to the reference's scenes, by ``motp-data detect``'s code."""
    res = detect_dataroot(gt, name, profile, seed, points_known, only_samples=set(ref.samples))
    return {t: res.get(t, []) for t in ref.samples}


def match_candidate(ref: Reference, results: dict[str, list[dict]] | Path) -> compare.Matched:
    """Match a candidate (a results mapping, written and read back as any file is, or a file)."""
    if isinstance(results, Path):
        cand, _ = read_detections(results, ref.tokens)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "candidate.json"
            write_detections(path, results)
            cand, _ = read_detections(path, ref.tokens)
    return compare.match(ref.root, cand, ref.samples, ref.centre_samples)


@dataclass
class DetectorComparison:
    """A candidate detection file (or profile) judged against a reference detector on the same GT."""

    reference: str
    candidate: str
    samples: int
    centre_samples: int
    verdicts: list[compare.Verdict]

    @property
    def passed(self) -> bool:
        return all(v.passed for v in self.verdicts if v.judged)

    def as_dict(self) -> dict:
        return {"reference": self.reference, "candidate": self.candidate, "samples": self.samples,
                "centre_samples": self.centre_samples, "passed": self.passed,
                "judged": sum(v.judged for v in self.verdicts),
                "failed": [v.name for v in self.verdicts if v.judged and not v.passed],
                "figures": [v.as_dict() for v in self.verdicts]}


def judge(ref: Reference, results: list[dict[str, list[dict]] | Path], name: str) -> DetectorComparison:
    """Judge a candidate against the reference, figure by figure; several candidates (draws of one
    profile) are pooled into one set of figures."""
    n_centre = len(ref.samples if ref.centre_samples is None else ref.centre_samples)
    matched = [match_candidate(ref, r) for r in results]
    pooled = matched[0]
    for m in matched[1:]:
        pooled = pooled.merged(m)
    return DetectorComparison(str(ref.path), name, len(ref.samples), n_centre, compare.compare(ref.matched, pooled))


def fit_visible_fraction(ref: Reference, gt: DatarootGT, name: str, profile: DetectorProfile,
                         seeds: list[int]) -> tuple[float, ...]:
    """``points_unknown.visible_fraction`` fitted to the reference: per range bin of the profile's
    ``range_edges_m``, the reference's recall (all tracking classes, GT inside the class range)
    divided by the profile's with every visible fraction 1 (mean over ``seeds``). Detection
    probability is proportional to the visible fraction, so one step fits it in expectation."""
    pu = replace(profile.points_unknown, visible_fraction=(1.0,) * len(profile.points_unknown.visible_fraction))
    flat = replace(profile, points_unknown=pu)
    edges = np.asarray(pu.range_edges_m)

    def recall(m: compare.Matched) -> np.ndarray:
        a = m.arrays()
        b = np.searchsorted(edges, a["gt_dist"], side="right")
        return np.asarray([a["gt_hit"][b == k].mean() if (b == k).any() else np.nan for k in range(len(edges) + 1)])

    real = recall(ref.matched)
    ours = np.mean([recall(match_candidate(ref, profile_detections(ref, gt, name, flat, s, False))) for s in seeds],
                   axis=0)
    return tuple(float(np.clip(r / o, 0.0, 1.0)) if o > 0 else 1.0 for r, o in zip(real, ours))


def _fmt(v: float) -> str:
    return "-" if v != v else f"{v:.3f}"


def comparison_table(c: DetectorComparison, judged_only: bool = False) -> str:
    lines = [f"reference: {c.reference}", f"candidate: {c.candidate}",
             f"{c.samples} samples, centre errors on {c.centre_samples}", "",
             "| figure | reference | candidate | n ref | n cand | rule | result |", "|---|---|---|---|---|---|---|"]
    for v in c.verdicts:
        if judged_only and not v.judged:
            continue
        result = "PASS" if v.passed else ("FAIL" if v.judged else "not judged")
        lines.append(f"| {v.name} | {_fmt(v.reference)} | {_fmt(v.candidate)} | {v.n_reference} | {v.n_candidate} "
                     f"| {v.rule} | {result} |")
    judged = [v for v in c.verdicts if v.judged]
    lines.append(f"\n{sum(v.passed for v in judged)} of {len(judged)} judged figures pass"
                 + ("" if c.passed else ": FAIL " + ", ".join(v.name for v in judged if not v.passed)))
    return "\n".join(lines)


def _detector_main(a: argparse.Namespace) -> int:
    """The ``--real-detections`` mode: exit 0 when every judged figure passes, 1 otherwise, 2 on bad input."""
    real = a.real_detections
    dataroot = a.dataroot or real.resolve().parent.parent
    alignment = a.alignment
    if alignment is None and (real.parent / "alignment.json").exists():
        alignment = real.parent / "alignment.json"
    try:
        version = a.version or find_version(dataroot)
        ref = load_reference(dataroot, version, real, alignment)
        if a.candidate is not None:
            c = judge(ref, [a.candidate], str(a.candidate))
        else:
            profile, name = load_profile(a.profile), Path(a.profile).stem
            gt = read_frames(dataroot, version)
            points_known = resolve_points(a.points, gt)
            if a.fit_visible:
                v = fit_visible_fraction(ref, gt, name, profile, list(range(a.fit_seeds)))
                print(f"points_unknown.visible_fraction fitted on {len(ref.samples)} samples of {real} "
                      f"(range edges {list(profile.points_unknown.range_edges_m)} m, seeds 0..{a.fit_seeds - 1}):\n"
                      f"    visible_fraction: [{', '.join(f'{x:.3f}' for x in v)}]")
                return 0
            seeds = list(range(a.seed, a.seed + a.draws))
            c = judge(ref, [profile_detections(ref, gt, name, profile, s, points_known) for s in seeds],
                      f"profile {a.profile} (seeds {seeds[0]}..{seeds[-1]} pooled, "
                      f"points {'known' if points_known else 'unknown'})")
    except (ValueError, FileNotFoundError) as e:  # DataError is a ValueError
        print(f"realism: {e}", file=sys.stderr)
        return 2
    print(comparison_table(c, judged_only=a.judged_only))
    if a.json:
        a.json.write_text(json.dumps(c.as_dict(), indent=1))
    return 0 if c.passed else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m streammotp.world.realism", description=__doc__.split("\n\n")[0])
    p.add_argument("--synth", type=Path, default=None, help="synthetic dataroot (motion and density tables)")
    p.add_argument("--real", type=Path, default=None, help="real nuScenes-format dataroot (motion and density tables)")
    p.add_argument("--synth-version", default=None)
    p.add_argument("--real-version", default=None)
    p.add_argument("--json", type=Path, default=None, help="also write the statistics / verdicts here")
    p.add_argument("--detections", action="store_true",
                   help="also measure each synthetic detector profile (<synth>/detections/*.json) against the GT")
    g = p.add_argument_group("a detector profile against a real detector on the same GT "
                             "(exit 0 pass, 1 fail, 2 bad input)")
    g.add_argument("--real-detections", type=Path, default=None, help="the real detector's detection-results JSON")
    g.add_argument("--profile", default=None, help="detector profile: a conf/detector name or a YAML path")
    g.add_argument("--candidate", type=Path, default=None, help="judge this detection file instead of a profile")
    g.add_argument("--dataroot", type=Path, default=None,
                   help="GT dataroot (default: the folder above the real file's)")
    g.add_argument("--version", default=None, help="table folder (default: the dataroot's only v1.0-*)")
    g.add_argument("--seed", type=int, default=0, help="first seed of the profile's draws")
    g.add_argument("--draws", type=int, default=3,
                   help="apply the profile with seeds seed..seed+N-1 and judge the draws pooled (default 3)")
    g.add_argument("--points", default="auto", choices=("auto", "known", "unknown"))
    g.add_argument("--alignment", type=Path, default=None,
                   help="alignment.json: centre errors on its fitted samples only (default: beside the real file)")
    g.add_argument("--judged-only", action="store_true", help="print only the judged figures")
    g.add_argument("--fit-visible", action="store_true",
                   help="print the profile's points_unknown.visible_fraction fitted to the real file, and stop")
    g.add_argument("--fit-seeds", type=int, default=4, help="seeds 0..N-1 averaged by --fit-visible")
    a = p.parse_args(argv)
    if a.real_detections is not None:
        if (a.profile is None) == (a.candidate is None):
            p.error("--real-detections needs exactly one of --profile and --candidate")
        return _detector_main(a)
    if a.synth is None or a.real is None:
        p.error("give --synth and --real (motion tables), or --real-detections with --profile (detector figures)")
    stats = {"synth": measure(a.synth, a.synth_version), "real": measure(a.real, a.real_version)}
    for n, s in stats.items():
        m = s["_meta"]
        print(f"{n}: {m['dataroot']} ({m['version']}): {m['scenes']} scenes, {m['samples']} keyframes")
    print("speed m/s, |accel| m/s^2, |yaw rate| rad/s (moving objects), objects per keyframe within the "
          "class evaluation range (visible = lidar+radar points > 0), track length in keyframes\n")
    print(table(stats))
    dets = sorted((a.synth / "detections").glob("*.json")) if a.detections else []
    if dets:
        quality = {d.stem: detector_quality(a.synth, d, a.synth_version) for d in dets}
        keys = list(next(iter(quality.values())))
        print("\ndetector profiles measured against the synthetic GT "
              "(tracking classes, class range, GT with points):\n")
        print("| profile | " + " | ".join(keys) + " |")
        print("|" + "---|" * (len(keys) + 1))
        for name, q in quality.items():
            print(f"| {name} | " + " | ".join(f"{q[k]:.3f}" for k in keys) + " |")
        stats["detectors"] = quality
    if a.json:
        a.json.write_text(json.dumps(stats, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
