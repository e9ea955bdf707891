"""The binary companion of a prediction file (predictions.json.sidecar): same results as the JSON
alone, ignored when stale or broken, its NaN refused, written atomically beside the JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from score_fixtures import VERSION, GTTables, build_score_root, make_predictions, make_submission
from streammotp.evaluation import SubmissionError, score
from streammotp.evaluation.cli import main as score_main
from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.prediction import evaluate_prediction, load_predictions, parse_predictions
from streammotp.evaluation.prediction_sidecar import (
    JsonDigest,
    ModeArray,
    digest_ahead,
    read_records,
    read_sidecar,
    sidecar_path,
    write_prediction_file,
    write_records,
)
from streammotp.nusc.classes import VEHICLE_CLASSES

pytestmark = [pytest.mark.shared]
SCENES = ["scene-0103", "scene-0916"]


@pytest.fixture(scope="module")
def root(mini_dataroot, tmp_path_factory):
    return build_score_root(mini_dataroot, tmp_path_factory.mktemp("score_sidecar") / "root")


@pytest.fixture(scope="module")
def gt(root):
    return GroundTruth.load(root, VERSION, "two")


@pytest.fixture(scope="module")
def preds(root):
    """Modes rounded to 1 mm, as motp-eval writes them."""
    data = make_predictions(GTTables(root), SCENES, seed=5)
    for entries in data["results"].values():
        for e in entries:
            e["modes"] = np.round(np.asarray(e["modes"]), 3).tolist()
    return data


def _dump(metrics: dict) -> str:
    return json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in metrics.items()},
                      sort_keys=True)


def _results(pf, gt) -> list[str]:
    out = []
    for kwargs in ({}, {"classes": VEHICLE_CLASSES, "tp_recall": 0.6}, {"horizons_s": (3,)}):
        m, pairs = evaluate_prediction(pf, gt, **kwargs)
        out.append(_dump(m))
        out.append(json.dumps({h: [(e.idx, a) for e, a in v] for h, v in pairs.items()}))
    return out


def _save(side, arrays) -> None:
    with open(side, "wb") as f:
        write_records(f, arrays)


def _edit_first_mode_number(path, same_size: bool) -> None:
    """Change the first number of the first ``modes`` array in the file: its last digit, or append a digit."""
    data = path.read_bytes()
    i = data.index(b'"modes": [[[') + len(b'"modes": [[[')
    j = min(data.index(b",", i), data.index(b"]", i))
    last = data[j - 1:j]
    new = (b"7" if last != b"7" else b"3") if same_size else last + b"1"
    path.write_bytes(data[:j - 1] + new + data[j:])


@pytest.fixture()
def written(tmp_path, preds):
    return write_prediction_file(tmp_path / "predictions.json", preds)


def test_companion_path_equals_json_path(written, gt, preds, capsys):
    side = read_sidecar(written)
    assert side is not None and isinstance(side.modes, ModeArray)
    fast = load_predictions(written, gt)
    assert isinstance(fast._texts, ModeArray)  # the companion was used
    json_only = load_predictions(written, gt, use_sidecar=False)
    assert not isinstance(json_only._texts, ModeArray)
    plain = parse_predictions(json.loads(written.read_text()), gt)
    assert _results(fast, gt) == _results(json_only, gt) == _results(plain, gt)
    np.testing.assert_array_equal(fast.modes, plain.modes)
    np.testing.assert_array_equal(fast.probs, plain.probs)
    assert capsys.readouterr().err == ""


def test_score_api_and_cli_read_the_companion_or_not(root, written, gt, tmp_path, capsys):
    sub = make_submission(GTTables(root), SCENES, seed=2, noise=0.2, score="const")
    res = tmp_path / "results.json"
    res.write_text(json.dumps(sub))
    a = score(root, VERSION, "two", str(res), str(written), gt=gt)
    b = score(root, VERSION, "two", str(res), str(written), gt=gt, use_sidecar=False)
    assert _dump(a) == _dump(b) and a["pred_pairs_3s"] > 50
    # The companion is trusted, not re-checked: a forged one with the right digest changes the numbers,
    # which --no-sidecar (files of unknown origin) does not read.
    arrays = read_records(sidecar_path(written))
    arrays["modes"] = arrays["modes"] + 5.0
    _save(sidecar_path(written), arrays)
    args = ["--dataroot", str(root), "--version", VERSION, "--split", "two", "--results", str(res),
            "--predictions", str(written), "--json"]
    capsys.readouterr()
    assert score_main(args) == 0
    forged = json.loads(capsys.readouterr().out)
    assert score_main([*args, "--no-sidecar"]) == 0
    honest = json.loads(capsys.readouterr().out)
    assert honest["minade_k6_3s"] == pytest.approx(b["minade_k6_3s"], abs=0) != forged["minade_k6_3s"]


@pytest.mark.parametrize("same_size", [True, False])
def test_json_edited_after_writing_ignores_the_companion(written, gt, capsys, same_size):
    before = next(e for v in json.loads(written.read_text())["results"].values() for e in v)["modes"][0][0][0]
    _edit_first_mode_number(written, same_size)
    edited = load_predictions(written, gt)
    err = capsys.readouterr().err
    assert f"ignoring {sidecar_path(written)}" in err and err.count("\n") == 1
    assert ("SHA-256 differs" if same_size else "size differs") in err
    assert not isinstance(edited._texts, ModeArray)
    plain = parse_predictions(json.loads(written.read_text()), gt)
    assert _results(edited, gt) == _results(load_predictions(written, gt, use_sidecar=False), gt) == _results(plain, gt)
    np.testing.assert_array_equal(edited.modes, plain.modes)
    after = next(e for v in json.loads(written.read_text())["results"].values() for e in v)["modes"][0][0][0]
    assert after != before and edited.modes_of([0])[0].tolist() == plain.modes[0].tolist()


@pytest.mark.parametrize("damage", ["truncated", "garbage", "npy", "npz", "format", "extra", "shape"])
def test_broken_companion_is_ignored(written, gt, capsys, damage):
    side = sidecar_path(written)
    expected = _results(load_predictions(written, gt, use_sidecar=False), gt)
    if damage == "truncated":
        side.write_bytes(side.read_bytes()[: side.stat().st_size // 2])
    elif damage == "garbage":
        side.write_bytes(b"\x93NUMPY not really" * 100)
    elif damage == "npy":
        with open(side, "wb") as f:
            np.save(f, np.zeros(3))
    elif damage == "npz":  # format 1
        arrays = read_records(side)
        with open(side, "wb") as f:
            np.savez(f, **arrays)
    elif damage == "extra":
        with open(side, "ab") as f:
            np.lib.format.write_array(f, np.zeros(1))
    else:
        arrays = read_records(side)
        if damage == "format":
            arrays["format"] = np.int64(99)
        else:
            arrays["modes"] = arrays["modes"][:, :, :-1]
        _save(side, arrays)
    pf = load_predictions(written, gt)
    err = capsys.readouterr().err
    assert f"ignoring {side}" in err and err.count("\n") == 1
    assert not isinstance(pf._texts, ModeArray)
    assert _results(pf, gt) == expected


def test_nan_in_companion_modes_names_the_entry(written, gt):
    side = sidecar_path(written)
    arrays = read_records(side)
    doc = json.loads(written.read_text())
    token, i = next((t, i) for t, v in doc["results"].items() for i, _ in enumerate(v) if i == 1)
    n = 0
    for t, v in doc["results"].items():  # the file-order index of that entry's modes
        if t == token:
            n += i
            break
        n += len(v)
    arrays["modes"][n, 2, 3, 1] = np.nan
    _save(side, arrays)
    with pytest.raises(SubmissionError, match=rf"sample '{token}' entry 1: modes has NaN or infinite values \(in its companion"):
        load_predictions(written, gt)


def test_writer_is_atomic_and_drops_a_companion_it_cannot_build(tmp_path, preds, gt):
    path = write_prediction_file(tmp_path / "predictions.json", preds)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["predictions.json", "predictions.json.sidecar"]
    assert json.loads(path.read_text()) == preds
    side = read_sidecar(path)
    flat = [e["modes"] for v in preds["results"].values() for e in v]
    np.testing.assert_array_equal(side.modes.modes, np.array(flat))
    assert side.ids == [e["tracking_id"] for v in preds["results"].values() for e in v]
    bad = json.loads(json.dumps(preds))
    token, entries = next((t, v) for t, v in bad["results"].items() if v)
    entries[0]["modes"] = entries[0]["modes"][:-1]  # K-1 modes: the fast reader refuses it
    write_prediction_file(path, bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["predictions.json"]
    with pytest.raises(SubmissionError, match=rf"sample '{token}' entry 0: modes must have shape"):
        load_predictions(path, gt)
    flat_modes = json.loads(json.dumps(preds))  # K x 2T numbers per mode: the right count, the wrong nesting
    token, entries = next((t, v) for t, v in flat_modes["results"].items() if v)
    entries[0]["modes"] = [sum(m, []) for m in entries[0]["modes"]]
    write_prediction_file(path, flat_modes)
    assert not sidecar_path(path).exists()
    with pytest.raises(SubmissionError, match=rf"sample '{token}' entry 0: modes must have shape"):
        load_predictions(path, gt)
    with pytest.raises(ValueError):
        write_prediction_file(path, {"meta": {}, "results": {"x": [{"modes": [[[float("nan"), 0.0]]]}]}})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["predictions.json"]  # nothing half-written


def test_companion_for_an_existing_file(tmp_path, preds, gt):
    """``python -m streammotp.evaluation.sidecar_cli P.json`` adds the companion to a file from elsewhere
    (the columns of the writer's companion for the same entries), with nothing on stderr."""
    import subprocess
    import sys

    def run(*args):
        return subprocess.run([sys.executable, "-m", "streammotp.evaluation.sidecar_cli", *map(str, args)],
                              capture_output=True, text=True)

    path = tmp_path / "theirs.json"
    path.write_text(json.dumps(preds, indent=1))  # another writer's layout
    proc = run(path)
    assert proc.returncode == 0 and proc.stdout.strip() == str(sidecar_path(path)) and proc.stderr == ""
    with_companion = load_predictions(path, gt)
    assert isinstance(with_companion._texts, ModeArray)
    assert _results(with_companion, gt) == _results(load_predictions(path, gt, use_sidecar=False), gt)
    ours = read_records(sidecar_path(write_prediction_file(tmp_path / "ours.json", preds)))
    theirs = read_records(sidecar_path(path))
    for key in ("head", "cls", "score", "xy", "probs", "modes"):  # the same entries, from another layout
        np.testing.assert_array_equal(theirs[key], ours[key])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"meta": {"dt": 0.5, "horizon": 2, "k": 1}, "results": {"x": [{"modes": 3}]}}))
    proc = run(bad)
    assert proc.returncode == 1 and "no companion" in proc.stderr and not sidecar_path(bad).exists()
    proc = run(tmp_path / "missing.json")
    assert proc.returncode == 1 and "missing.json" in proc.stderr
    assert run().returncode == 2 and run("--help").returncode == 0


def test_a_file_without_entries_has_a_companion_too(tmp_path, gt):
    doc = {"meta": {"dt": 0.5, "horizon": 12, "k": 6}, "results": {t: [] for t in gt.sample_tokens}}
    path = write_prediction_file(tmp_path / "predictions.json", doc)
    assert read_sidecar(path).modes.modes.shape == (0, 6, 12, 2)
    pf = load_predictions(path, gt)
    assert isinstance(pf._texts, ModeArray)
    assert _results(pf, gt) == _results(load_predictions(path, gt, use_sidecar=False), gt)
    assert evaluate_prediction(pf, gt)[0]["pred_pairs_3s"] == 0


def test_entries_of_samples_outside_the_split_and_shuffled_order(tmp_path, gt, preds):
    """A custom split allows samples of other scenes: their entries come first in the file (and the split's
    samples in reverse order), so reference order and scoring order differ; every path agrees."""
    other = sorted(gt.all_sample_tokens - set(gt.sample_tokens))[0]
    first = next(v for v in preds["results"].values() if len(v) >= 2)
    doc = {"meta": preds["meta"], "results": {other: json.loads(json.dumps(first[:2]))}}
    doc["results"].update(reversed(list(preds["results"].items())))
    path = write_prediction_file(tmp_path / "predictions.json", doc)
    fast = load_predictions(path, gt)
    assert isinstance(fast._texts, ModeArray) and fast._refs[0] != 0
    plain = parse_predictions(json.loads(path.read_text()), gt)
    assert _results(fast, gt) == _results(load_predictions(path, gt, use_sidecar=False), gt) == _results(plain, gt)
    np.testing.assert_array_equal(fast.modes, plain.modes)


def test_digest_ahead_is_the_json_sha256(written, gt, tmp_path, capsys):
    import hashlib

    ahead = digest_ahead(written)
    assert isinstance(ahead, JsonDigest) and ahead.value() == hashlib.sha256(written.read_bytes()).digest()
    pf = load_predictions(written, gt, digest=ahead)  # what score() does: hashed while the GT loads
    assert isinstance(pf._texts, ModeArray) and capsys.readouterr().err == ""
    alone = tmp_path / "alone.json"
    alone.write_bytes(written.read_bytes())
    assert digest_ahead(alone) is None  # no companion: nothing to check, nothing hashed
    empty = tmp_path / "empty.json"
    empty.write_bytes(b"")
    assert JsonDigest(empty).value() == hashlib.sha256(b"").digest()
    with pytest.raises(FileNotFoundError):
        JsonDigest(tmp_path / "missing.json").value()
    other = JsonDigest(empty)  # a digest of other bytes: the companion is not this file's
    pf = load_predictions(written, gt, digest=other)
    assert "SHA-256 differs" in capsys.readouterr().err and not isinstance(pf._texts, ModeArray)


def test_companion_columns_keep_id_types_and_cover_every_entry(tmp_path, gt, preds, capsys):
    """Integer and string tracking ids keep their types; an entry the JSON path never reads (a sample outside
    the split) that fails the checks means no companion, and the JSON path gives the same result."""
    doc = json.loads(json.dumps(preds))
    for i, e in enumerate(e for v in doc["results"].values() for e in v):
        if i % 3 == 0:
            e["tracking_id"] = i  # ints among the strings: "1" and 1 are different tracks
    path = write_prediction_file(tmp_path / "predictions.json", doc)
    side = read_sidecar(path)
    assert side.ids == [e["tracking_id"] for v in doc["results"].values() for e in v]
    assert _results(load_predictions(path, gt), gt) == _results(parse_predictions(doc, gt), gt)
    other = sorted(gt.all_sample_tokens - set(gt.sample_tokens))[0]
    bad = json.loads(json.dumps(doc))
    bad["results"][other] = [dict(next(e for v in doc["results"].values() for e in v), tracking_name="tram")]
    path = write_prediction_file(tmp_path / "predictions.json", bad)
    assert not sidecar_path(path).exists()
    assert _results(load_predictions(path, gt), gt) == _results(parse_predictions(doc, gt), gt)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("damage", ["probs", "xy", "ids", "counts", "cls"])
def test_forged_companion_columns(written, gt, capsys, damage):
    """Non-finite numbers are refused naming the entry; columns that do not fit together are ignored."""
    side = sidecar_path(written)
    arrays = read_records(side)
    head = json.loads(arrays["head"].tobytes())
    if damage in ("probs", "xy"):
        counts = [n for _, n in head["samples"]]
        j = next(j for j, n in enumerate(counts) if n > 2)
        arrays[damage][sum(counts[:j]) + 2, 0] = np.inf
        _save(side, arrays)
        token = head["samples"][j][0]
        field = "probs" if damage == "probs" else "translation"
        with pytest.raises(SubmissionError, match=rf"sample '{token}' entry 2: {field} has NaN or infinite values"):
            load_predictions(written, gt)
        return
    if damage == "ids":
        head["ids"] = head["ids"][:-1]
    elif damage == "counts":
        head["samples"][0][1] += 1
    else:
        arrays["cls"][0] = 99
    arrays["head"] = np.frombuffer(json.dumps(head).encode(), np.uint8)
    _save(side, arrays)
    pf = load_predictions(written, gt)
    err = capsys.readouterr().err
    assert f"ignoring {side}" in err and "not of one file" in err
    assert not isinstance(pf._texts, ModeArray)
