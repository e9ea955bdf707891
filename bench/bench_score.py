"""motp-score against the devkit, whole process against whole process, on one synthetic dataroot.

Tracking: ``motp-score --json`` vs a process running ``TrackingEval(...).main()``
('tracking_nips_2019', no plots) on the same dataroot, split and submission. Prediction: a process
scoring the prediction file with ``streammotp.evaluation`` vs one running the devkit's MinADEK /
MinFDEK / MissRateTopK loop over ``PredictHelper.get_future_for_agent`` on the challenge-format
export of the same pairs (the devkit has no detection matching). Values are checked identical
(counts exactly, the rest within 1e-6) and the ratio is measured in the same run. Ours runs with a
GT cache folder of its own, cold (first run: the tables are parsed and the cache written) and warm
(the cache of the unchanged dataroot read, as in every later scoring); a last row runs the whole
``motp-score --results --predictions`` against both devkit processes together.

    python -m bench bench_score [--scenes=10] [--split=synth_val]

The submission is made from GT with noise, dropped boxes, id switches, duplicates and random
per-track scores (so all 40 recall thresholds are distinct, as with a real tracker).
"""

from __future__ import annotations

import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
VERSION = "v1.0-trainval"
TRACK_KEYS = ("amota", "amotp", "mota", "motar", "motp", "recall", "faf", "ids", "frag", "tp", "fp", "fn", "mt", "ml")
COUNT_KEYS = {"ids", "frag", "tp", "fp", "fn", "mt", "ml"}

_DEVKIT_TRACKING = """
import json, sys, tempfile
from nuscenes.eval.common.config import config_factory
from nuscenes.eval.tracking.evaluate import TrackingEval
root, version, split, results = sys.argv[1:5]
ev = TrackingEval(config_factory('tracking_nips_2019'), results, split, tempfile.mkdtemp(), version, root, verbose=False)
m = ev.main(render_curves=False)
print(json.dumps({k: m[k] for k in %r}))
""" % (TRACK_KEYS,)

_DEVKIT_PREDICTION = """
import json, sys, time
import numpy as np
from nuscenes import NuScenes
from nuscenes.prediction import PredictHelper
from nuscenes.eval.prediction.data_classes import Prediction
from nuscenes.eval.prediction.metrics import MinADEK, MinFDEK, MissRateTopK, RowMean
root, version = sys.argv[1:3]
helper = PredictHelper(NuScenes(version, dataroot=root, verbose=False))
out = {}
t0 = time.perf_counter()
for h, path in zip((3, 6), sys.argv[3:5]):
    entries = json.load(open(path))
    metrics = {'minade': MinADEK([1, 6], [RowMean()]), 'minfde': MinFDEK([1, 6], [RowMean()]),
               'mr': MissRateTopK([1, 6], [RowMean()], tolerance=2.0)}
    rows = {n: [] for n in metrics}
    for e in entries:
        p = Prediction.deserialize(e)
        fut = helper.get_future_for_agent(p.instance, p.sample, h, in_agent_frame=False)
        for n, m in metrics.items():
            rows[n].append(m(fut, p)[0])
    for n, m in metrics.items():
        for k, v in zip((1, 6), m.aggregators[0](np.array(rows[n]))):
            out[f'{n}_k{k}_{h}s'] = v
out['scoring_s'] = time.perf_counter() - t0
print(json.dumps(out))
"""

_OURS_PREDICTION = """
import json, sys, time
from streammotp.evaluation import load_ground_truth
from streammotp.evaluation.prediction import evaluate_prediction, load_predictions
root, version, split, path = sys.argv[1:5]
gt = load_ground_truth(root, version, split)
pf = load_predictions(path, gt)
t0 = time.perf_counter()
m, _ = evaluate_prediction(pf, gt)
out = {k: v for k, v in m.items() if k.startswith(('minade', 'minfde', 'mr_'))}
out['scoring_s'] = time.perf_counter() - t0
print(json.dumps(out))
"""


def _opt(argv: list[str], name: str, default: str) -> str:
    for a in argv:
        if a.startswith(f"--{name}="):
            return a.split("=", 1)[1]
    return default


def _synth(out: Path, scenes: int) -> None:
    stamp = out / ".bench-complete"
    if stamp.exists() and stamp.read_text() == str(scenes):
        return
    from streammotp.world.cli import main as synth_main

    shutil.rmtree(out, ignore_errors=True)
    n_val = max(1, scenes // 5)
    rc = synth_main([f"out={out}", "progress=false", "synth.seed=0", "synth.detectors=[gt]",
                     f"synth.num_train_scenes={scenes - n_val}", f"synth.num_val_scenes={n_val}"])
    if rc != 0:
        raise RuntimeError(f"motp-data synth failed (exit {rc})")
    stamp.write_text(str(scenes))


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(cmd: list[str], **extra_env: str) -> tuple[float, float, dict]:
    """Wall and CPU seconds of one whole process, and the JSON of its last output line."""
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONWARNINGS="ignore", **extra_env)
    c0, t0 = _cpu_children(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    dt, dc = time.perf_counter() - t0, _cpu_children() - c0
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed:\n{proc.stderr[-2000:]}")
    return dt, dc, json.loads(proc.stdout.strip().splitlines()[-1])


def _same(a: dict, b: dict, keys) -> list[tuple[str, float, float]]:
    bad = []
    for k in keys:
        x, y = a[k], b[k]
        x = float("nan") if x is None else x
        y = float("nan") if y is None else y
        if math.isnan(x) and math.isnan(y):
            continue
        if (k in COUNT_KEYS and x != y) or abs(x - y) > 1e-6:
            bad.append((k, x, y))
    return bad


def main(argv: list[str]) -> int:
    scenes = int(_opt(argv, "scenes", "10"))
    split = _opt(argv, "split", "synth_val")
    root = HERE / "results" / f"synth-score-{scenes}"
    _synth(root, scenes)
    sys.path.insert(0, str(ROOT / "tests"))
    from score_fixtures import GTTables, make_predictions, make_submission

    from streammotp.evaluation.gt import GroundTruth
    from streammotp.evaluation.prediction import parse_predictions
    from streammotp.evaluation.prediction_format import to_devkit
    from streammotp.evaluation.splits import scenes_of_split

    names = list(scenes_of_split(root, VERSION, split))
    tables = GTTables(root, VERSION)
    sub = make_submission(tables, names, seed=0, noise=0.3, drop=0.1, switch=0.02, dup=0.05, far=20, score="track")
    preds = make_predictions(tables, names, seed=0)
    n_samples = len(sub["results"])
    n_boxes = sum(len(v) for v in sub["results"].values())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        res_path, pred_path = tmp / "results.json", tmp / "predictions.json"
        res_path.write_text(json.dumps(sub))
        pred_path.write_text(json.dumps(preds))
        pred_bytes = pred_path.stat().st_size
        gt = GroundTruth.load(root, VERSION, split)  # no cache: the timed processes must not find one of ours
        pf = parse_predictions(preds, gt)
        dk_paths, n_pairs = [], {}
        for h in (3, 6):
            p = tmp / f"devkit_{h}s.json"
            entries = to_devkit(pf, gt, h)
            n_pairs[f"pairs_{h}s"] = len(entries)
            p.write_text(json.dumps(entries))
            dk_paths.append(str(p))
        py = sys.executable
        motp_score = str(Path(py).with_name("motp-score"))
        ours_cmd = [motp_score, "--dataroot", str(root), "--version", VERSION, "--split", split,
                    "--results", str(res_path), "--json"]
        load0 = os.getloadavg()[0]
        # Ours runs with a GT cache folder of its own: first cold (the cache is built: tables parsed as
        # without a cache), then warm (the cache of an unchanged dataroot is read, as every later scoring).
        cache = {"STREAMMOTP_SCORE_CACHE": str(tmp / "gt-cache")}
        pred_cmd = [py, "-c", _OURS_PREDICTION, str(root), VERSION, split, str(pred_path)]
        full_cmd = [*ours_cmd, "--predictions", str(pred_path)]
        tp_cold, cp_cold, pours_cold = _timed(pred_cmd, **cache)
        tp_ours, cp_ours, pours = _timed(pred_cmd, **cache)
        tp_dk, cp_dk, pdk = _timed([py, "-c", _DEVKIT_PREDICTION, str(root), VERSION, *dk_paths])
        shutil.rmtree(tmp / "gt-cache")
        t_cold, c_cold, ours_cold = _timed(ours_cmd, **cache)
        t_ours, c_ours, ours = _timed(ours_cmd, **cache)
        tf_ours, cf_ours, full = _timed(full_cmd, **cache)
        t_dk, c_dk, dk = _timed([py, "-c", _DEVKIT_TRACKING, str(root), VERSION, split, str(res_path)])
    s_ours, s_dk = pours.pop("scoring_s"), pdk.pop("scoring_s")
    pours_cold.pop("scoring_s")
    bad_t = _same(ours, dk, TRACK_KEYS) + _same(ours_cold, dk, TRACK_KEYS) + _same(full, dk, TRACK_KEYS)
    bad_p = _same(pours, pdk, sorted(pdk)) + _same(pours_cold, pdk, sorted(pdk)) + _same(full, pdk, sorted(pdk))
    rows = [
        ("tracking, GT cache cold", t_cold, t_dk, c_cold, c_dk, not bad_t),
        ("tracking, GT cache warm", t_ours, t_dk, c_ours, c_dk, not bad_t),
        ("prediction, GT cache cold", tp_cold, tp_dk, cp_cold, cp_dk, not bad_p),
        ("prediction, GT cache warm", tp_ours, tp_dk, cp_ours, cp_dk, not bad_p),
        ("motp-score --predictions, warm (devkit: both)", tf_ours, t_dk + tp_dk, cf_ours, c_dk + cp_dk, not (bad_t or bad_p)),
    ]
    print(f"dataroot: {scenes} synthetic scenes (one 2-core CPU, OMP_NUM_THREADS=1), split {split}: {n_samples} samples, {n_boxes} submitted boxes; "
          f"load average before: {load0:.1f}, after: {os.getloadavg()[0]:.1f}")
    print(f"{'task':<48}{'ours wall s':>12}{'devkit wall s':>14}{'wall x':>8}{'ours cpu s':>12}{'devkit cpu s':>13}"
          f"{'cpu x':>8}  identical")
    for name, a, b, ca, cb, ok in rows:
        print(f"{name:<48}{a:>12.2f}{b:>14.2f}{b / a:>7.1f}x{ca:>12.2f}{cb:>13.2f}{cb / ca:>7.1f}x  {ok}")
    print(f"prediction metrics alone (tables loaded, pairs known): ours {s_ours:.3f} s, devkit loop {s_dk:.3f} s, "
          f"{s_dk / s_ours:.1f}x (ours also matches detections to GT and computes tc and MRFDE)")
    if bad_t or bad_p:
        print(f"DIFFERENT VALUES: tracking {bad_t} prediction {bad_p}")
    result = {
        "scenes": scenes, "split": split, "samples": n_samples, "boxes": n_boxes, "cpu_threads": 1,
        "prediction_file_bytes": pred_bytes, "load_average": [load0, os.getloadavg()[0]],
        "tracking": {"ours_s": t_ours, "devkit_s": t_dk, "speedup": t_dk / t_ours, "ours_cpu_s": c_ours,
                     "devkit_cpu_s": c_dk, "cpu_speedup": c_dk / c_ours, "identical": not bad_t, "amota": ours["amota"],
                     "cold_ours_s": t_cold, "cold_ours_cpu_s": c_cold, "cold_cpu_speedup": c_dk / c_cold},
        "prediction": {"ours_s": tp_ours, "devkit_s": tp_dk, "speedup": tp_dk / tp_ours, "ours_cpu_s": cp_ours,
                       "devkit_cpu_s": cp_dk, "cpu_speedup": cp_dk / cp_ours, "identical": not bad_p,
                       "cold_ours_s": tp_cold, "cold_ours_cpu_s": cp_cold, "cold_cpu_speedup": cp_dk / cp_cold,
                       "metrics_only_ours_s": s_ours, "metrics_only_devkit_s": s_dk,
                       **n_pairs},
        "motp_score_with_predictions": {"ours_s": tf_ours, "ours_cpu_s": cf_ours, "devkit_s": t_dk + tp_dk,
                                        "devkit_cpu_s": c_dk + cp_dk, "cpu_speedup": (c_dk + cp_dk) / cf_ours},
    }
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "score.json").write_text(json.dumps(result, indent=2))
    return 0 if not (bad_t or bad_p) else 1
