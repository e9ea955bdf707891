"""motp-score against the devkit, whole process against whole process, on one synthetic dataroot.

Tracking: ``motp-score --json`` vs a process running ``TrackingEval(...).main()``
('tracking_nips_2019', no plots) on the same dataroot, split and submission. Prediction: a process
scoring the prediction file with ``streammotp.evaluation`` vs one running the devkit's MinADEK /
MinFDEK / MissRateTopK loop over ``PredictHelper.get_future_for_agent`` on the challenge-format
export of the same pairs (the devkit has no detection matching). Values are checked identical
(counts exactly, the rest within 1e-6) and the ratio is measured in the same run (the median of a few
runs per process: one 2-core machine shared with other work is noisy). Ours runs with a
GT cache folder of its own, cold (first run: the tables are parsed and the cache written) and warm
(the cache of the unchanged dataroot read, as in every later scoring); a last row runs the whole
``motp-score --results --predictions`` against both devkit processes together.

The prediction file is written as motp-eval writes it: entries rounded by the collector's
``prediction_entry`` (modes to 1 mm), strict JSON. Timed processes run with Python's bytecode cache on
(as in any install; a warm-up import compiles our modules first, the devkit's are compiled by pip).

    python -m bench bench_score [--scenes=10] [--split=synth_val] [--only=prediction]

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

from bench.options import option

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
VERSION = "v1.0-trainval"
TRACK_KEYS = ("amota", "amotp", "mota", "motar", "motp", "recall", "faf", "ids", "frag", "tp", "fp", "fn", "mt", "ml")
COUNT_KEYS = {"ids", "frag", "tp", "fp", "fn", "mt", "ml"}
REPEATS = 5  # our processes (< 1 s each): the run of median wall time is reported
DEVKIT_REPEATS = 3  # the devkit's prediction process (~6 s); its tracking process (~100 s) runs once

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


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONWARNINGS="ignore", **extra)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _timed(cmd: list[str], **extra_env: str) -> tuple[float, float, dict]:
    """Wall and CPU seconds of one whole process, and the JSON of its last output line."""
    env = _env(**extra_env)
    c0, t0 = _cpu_children(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    dt, dc = time.perf_counter() - t0, _cpu_children() - c0
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed:\n{proc.stderr[-2000:]}")
    return dt, dc, json.loads(proc.stdout.strip().splitlines()[-1])


def _median_run(cmd: list[str], repeats: int, before=None, **extra_env: str) -> tuple[float, float, dict]:
    """:func:`_timed` ``repeats`` times (``before()`` ahead of each run): the run of median wall time. Every
    run's output must be the same (timing fields aside)."""
    runs = []
    for _ in range(repeats):
        if before is not None:
            before()
        runs.append(_timed(cmd, **extra_env))
    strip = [{k: v for k, v in out.items() if not k.endswith("_s")} for _, _, out in runs]
    if any(x != strip[0] for x in strip):
        raise RuntimeError(f"{cmd[:3]}: runs disagree: {strip}")
    return sorted(runs, key=lambda r: r[0])[len(runs) // 2]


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


def _motp_eval_file(preds: dict, path: Path) -> Path:
    """``preds`` written as motp-eval writes its prediction file (the collector's rounding, strict JSON)."""
    import numpy as np

    from streammotp.atomic import write_json_atomic
    from streammotp.tracking.writers import prediction_entry

    doc = {"meta": dict(preds["meta"]), "results": {
        token: [prediction_entry(e["tracking_id"], e["tracking_name"], e["tracking_score"], e["translation"],
                                 np.asarray(e["modes"]), e["probs"]) for e in entries]
        for token, entries in preds["results"].items()}}
    return write_json_atomic(path, doc, allow_nan=False)


def main(argv: list[str]) -> int:
    scenes = int(option(argv, "scenes", "10"))
    split = option(argv, "split", "synth_val")
    with_tracking = option(argv, "only", "all") != "prediction"
    root = HERE / "results" / f"synth-score-{scenes}"
    _synth(root, scenes)
    sys.path.insert(0, str(ROOT / "tests"))
    from score_fixtures import GTTables, make_predictions, make_submission

    from streammotp.evaluation.gt import GroundTruth
    from streammotp.evaluation.prediction import load_predictions
    from streammotp.evaluation.prediction_format import to_devkit
    from streammotp.evaluation.splits import scenes_of_split

    names = list(scenes_of_split(root, VERSION, split))
    tables = GTTables(root, VERSION)
    sub = make_submission(tables, names, seed=0, noise=0.3, drop=0.1, switch=0.02, dup=0.05, far=20, score="track")
    preds = make_predictions(tables, names, seed=0)
    n_samples = len(sub["results"])
    n_boxes = sum(len(v) for v in sub["results"].values())
    n_entries = sum(len(v) for v in preds["results"].values())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        res_path = tmp / "results.json"
        res_path.write_text(json.dumps(sub))
        (tmp / "eval").mkdir()
        pred_path = _motp_eval_file(preds, tmp / "eval" / "predictions.json")
        pred_bytes = pred_path.stat().st_size
        gt = GroundTruth.load(root, VERSION, split)  # no cache: the timed processes must not find one of ours
        pf = load_predictions(pred_path, gt)  # the JSON as scoring reads it
        dk_paths, n_pairs = [], {}
        for h in (3, 6):
            p = tmp / f"devkit_{h}s.json"
            entries = to_devkit(pf, gt, h)
            n_pairs[f"pairs_{h}s"] = len(entries)
            p.write_text(json.dumps(entries))
            dk_paths.append(str(p))
        py = sys.executable
        motp_score = str(Path(py).with_name("motp-score"))
        subprocess.run([py, "-c", "import streammotp.evaluation.cli, streammotp.evaluation.prediction"],
                       check=True, env=_env(), cwd=ROOT)  # bytecode of our modules, as after an install
        ours_cmd = [motp_score, "--dataroot", str(root), "--version", VERSION, "--split", split,
                    "--results", str(res_path), "--json"]
        load0 = os.getloadavg()[0]
        # Ours runs with a GT cache folder of its own: first cold (the cache is built: tables parsed as
        # without a cache), then warm (the cache of an unchanged dataroot is read, as every later scoring).
        cache = {"STREAMMOTP_SCORE_CACHE": str(tmp / "gt-cache")}

        def pred_cmd(path: Path) -> list[str]:
            return [py, "-c", _OURS_PREDICTION, str(root), VERSION, split, str(path)]

        full_cmd = [*ours_cmd, "--predictions", str(pred_path)]
        def cold() -> None:
            shutil.rmtree(tmp / "gt-cache", ignore_errors=True)

        pred_runs = {"cold": _median_run(pred_cmd(pred_path), REPEATS, cold, **cache),
                     "warm": _median_run(pred_cmd(pred_path), REPEATS, **cache)}
        tp_dk, cp_dk, pdk = _median_run([py, "-c", _DEVKIT_PREDICTION, str(root), VERSION, *dk_paths], DEVKIT_REPEATS)
        if with_tracking:
            t_cold, c_cold, ours_cold = _median_run(ours_cmd, REPEATS, cold, **cache)
            t_ours, c_ours, ours = _median_run(ours_cmd, REPEATS, **cache)
            tf_ours, cf_ours, full = _median_run(full_cmd, REPEATS, **cache)
            t_dk, c_dk, dk = _timed([py, "-c", _DEVKIT_TRACKING, str(root), VERSION, split, str(res_path)])
    s_dk = pdk.pop("scoring_s")
    s_ours = pred_runs["warm"][2]["scoring_s"]
    for run in pred_runs.values():
        run[2].pop("scoring_s")
    bad_t, bad_p = [], []
    if with_tracking:
        bad_t = _same(ours, dk, TRACK_KEYS) + _same(ours_cold, dk, TRACK_KEYS) + _same(full, dk, TRACK_KEYS)
        bad_p = _same(full, pdk, sorted(pdk))
    for run in pred_runs.values():
        bad_p += _same(run[2], pdk, sorted(pdk))
    rows = [
        ("tracking, GT cache cold", "results.json", t_cold, t_dk, c_cold, c_dk, not bad_t),
        ("tracking, GT cache warm", "results.json", t_ours, t_dk, c_ours, c_dk, not bad_t),
    ] if with_tracking else []
    for state, (t, c, _) in pred_runs.items():
        rows.append((f"prediction, GT cache {state}", "eval/predictions.json", t, tp_dk, c, cp_dk, not bad_p))
    if with_tracking:
        rows.append(("motp-score --predictions, warm (devkit: both)", "eval/predictions.json", tf_ours, t_dk + tp_dk,
                     cf_ours, c_dk + cp_dk, not (bad_t or bad_p)))
    print(f"dataroot: {scenes} synthetic scenes (one 2-core CPU, OMP_NUM_THREADS=1), split {split}: {n_samples} samples, "
          f"{n_boxes} submitted boxes, {n_entries} prediction entries (K=6, T=12; JSON {pred_bytes / 1e6:.1f} MB); "
          f"load average before: {load0:.1f}, after: {os.getloadavg()[0]:.1f}")
    print(f"median of {REPEATS} runs of ours, {DEVKIT_REPEATS} of the devkit's prediction process, 1 of its tracking process")
    print(f"{'task':<48}{'ours read':<38}{'ours wall s':>12}{'devkit wall s':>14}{'wall x':>8}{'ours cpu s':>12}"
          f"{'devkit cpu s':>13}{'cpu x':>8}  identical")
    for name, src, a, b, ca, cb, ok in rows:
        print(f"{name:<48}{src:<38}{a:>12.2f}{b:>14.2f}{b / a:>7.1f}x{ca:>12.2f}{cb:>13.2f}{cb / ca:>7.1f}x  {ok}")
    print("devkit read: the challenge-format export of the scored pairs (devkit_3s.json, devkit_6s.json) and the tables")
    print(f"prediction metrics alone (tables loaded, pairs known): ours {s_ours:.3f} s, devkit loop {s_dk:.3f} s, "
          f"{s_dk / s_ours:.1f}x (ours also matches detections to GT and computes tc and MRFDE)")
    if bad_t or bad_p:
        print(f"DIFFERENT VALUES: tracking {bad_t} prediction {bad_p}")
    pred_json = {state: {"ours_s": t, "ours_cpu_s": c, "speedup": tp_dk / t, "cpu_speedup": cp_dk / c}
                 for state, (t, c, _) in pred_runs.items()}
    if not with_tracking:
        print("(--only=prediction: tracking rows skipped, bench/results/score.json left as it was)")
        return 0 if not bad_p else 1
    result = {
        "scenes": scenes, "split": split, "samples": n_samples, "boxes": n_boxes, "cpu_threads": 1,
        "repeats": {"ours": REPEATS, "devkit_prediction": DEVKIT_REPEATS, "devkit_tracking": 1},
        "prediction_entries": n_entries, "prediction_file_bytes": pred_bytes,
        "load_average": [load0, os.getloadavg()[0]],
        "tracking": {"ours_s": t_ours, "devkit_s": t_dk, "speedup": t_dk / t_ours, "ours_cpu_s": c_ours,
                     "devkit_cpu_s": c_dk, "cpu_speedup": c_dk / c_ours, "identical": not bad_t, "amota": ours["amota"],
                     "cold_ours_s": t_cold, "cold_ours_cpu_s": c_cold, "cold_cpu_speedup": c_dk / c_cold},
        "prediction": {"devkit_s": tp_dk, "devkit_cpu_s": cp_dk, "identical": not bad_p, **pred_json,
                       "ours_s": pred_runs["warm"][0], "speedup": tp_dk / pred_runs["warm"][0],
                       "metrics_only_ours_s": s_ours, "metrics_only_devkit_s": s_dk, **n_pairs},
        "motp_score_with_predictions": {"ours_s": tf_ours, "ours_cpu_s": cf_ours, "devkit_s": t_dk + tp_dk,
                                        "devkit_cpu_s": c_dk + cp_dk, "cpu_speedup": (c_dk + cp_dk) / cf_ours},
    }
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "score.json").write_text(json.dumps(result, indent=2))
    return 0 if not (bad_t or bad_p) else 1
