"""Corrupt ground truth is refused the same way by the scorer (``motp-score``) and the reader
(``motp-data info``): exit 2 with one error naming the file, the record (token) and the field; and a
JSON file nested too deeply for the parser is refused, not a RecursionError; a --tp-recall or
eval.tp_recall outside (0, 1] is refused."""

from __future__ import annotations

import json
import math

import pytest

from data_fixtures import TINY_VAL, TINY_VERSION, copy_dataroot, tiny_dataroot, tok  # noqa: F401
from streammotp.data.cli import main as motp_data
from streammotp.evaluation.cli import main as motp_score

VICTIM = tok("scene-0002", "ann", 0, 1)  # an annotation of the scored split (tiny_val = scene-0002)
DEEP = "[" * 200_000 + "]" * 200_000


def _victim(rows: list[dict]) -> dict:
    return next(r for r in rows if r["token"] == VICTIM)


def _update(**fields):
    return lambda rows: _victim(rows).update(fields)


def _drop(field):
    return lambda rows: _victim(rows).pop(field)


# (edit of sample_annotation.json's records, the field the error must name)
RECORD_CASES = {
    "duplicated_record": (lambda rows: rows.append(dict(_victim(rows))), "token"),
    "nan_translation": (_update(translation=[math.nan, 0.0, 1.0]), "translation"),
    "inf_translation": (_update(translation=[1.0, math.inf, 1.0]), "translation"),
    "sample_token_points_nowhere": (_update(sample_token="f" * 32), "sample_token"),
    "missing_translation": (_drop("translation"), "translation"),
    "string_num_lidar_pts": (_update(num_lidar_pts="5"), "num_lidar_pts"),
}


@pytest.fixture
def broken_root(tiny_dataroot, tmp_path, monkeypatch):  # noqa: F811
    monkeypatch.setenv("STREAMMOTP_SCORE_CACHE", str(tmp_path / "score-cache"))
    return copy_dataroot(tiny_dataroot, tmp_path / "root")


def _both_refuse(root, tmp_path, capsys, *names: str) -> None:
    """motp-score and motp-data info each exit 2 with one error line containing every one of ``names``."""
    results = tmp_path / "results.json"
    samples = json.loads((root / TINY_VERSION / "sample.json").read_text())
    results.write_text(json.dumps({"meta": {}, "results": {s["token"]: [] for s in samples}}))
    capsys.readouterr()
    rc = motp_score(["--dataroot", str(root), "--version", TINY_VERSION, "--split", TINY_VAL, "--results", str(results)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and all(n in err for n in names), err
    rc = motp_data(["info", f"dataroot={root}", f"version={TINY_VERSION}"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and all(n in err for n in names), err


@pytest.mark.parametrize("case", sorted(RECORD_CASES))
def test_corrupt_annotation_is_refused_naming_file_record_and_field(broken_root, tmp_path, capsys, case):
    edit, field = RECORD_CASES[case]
    path = broken_root / TINY_VERSION / "sample_annotation.json"
    rows = json.loads(path.read_text())
    edit(rows)
    path.write_text(json.dumps(rows))
    _both_refuse(broken_root, tmp_path, capsys, str(path), repr(VICTIM), repr(field))


@pytest.mark.parametrize("table", ["sample_annotation", "instance"])
@pytest.mark.parametrize("text", ['{"records": []}', '[{"token": "a", ', DEEP], ids=["dict", "invalid", "deep"])
def test_a_table_that_is_no_json_list_is_refused_naming_the_file(broken_root, tmp_path, capsys, table, text):
    path = broken_root / TINY_VERSION / f"{table}.json"
    path.write_text(text)
    _both_refuse(broken_root, tmp_path, capsys, str(path), "list" if text.startswith("{") else "not valid JSON")


def test_deeply_nested_submission_is_refused(tiny_dataroot, tmp_path, capsys, monkeypatch):  # noqa: F811
    monkeypatch.setenv("STREAMMOTP_SCORE_CACHE", "off")
    results = tmp_path / "deep.json"
    results.write_text(DEEP)
    rc = motp_score(["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", TINY_VAL,
                     "--results", str(results)])
    err = capsys.readouterr().err
    assert rc == 2 and str(results) in err and "not valid JSON" in err, err


@pytest.mark.parametrize("value", ["-1", "0", "2", "nan", "inf"])
def test_tp_recall_outside_0_1_is_refused(tiny_dataroot, tmp_path, capsys, monkeypatch, value):  # noqa: F811
    from streammotp.evaluation import score
    from streammotp.config_types import build
    from streammotp.tracking.config import EvalConfig

    monkeypatch.setenv("STREAMMOTP_SCORE_CACHE", "off")
    results = tmp_path / "results.json"
    results.write_text(json.dumps({"meta": {}, "results": {}}))
    args = ["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", TINY_VAL, "--results", str(results)]
    with pytest.raises(SystemExit) as exit_:
        motp_score(args + ["--tp-recall", value])
    assert exit_.value.code == 2
    assert "argument --tp-recall: value must be a recall in (0, 1]" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"tp_recall must be a recall in \(0, 1\]"):
        score(tiny_dataroot, TINY_VERSION, TINY_VAL, results, tp_recall=float(value))
    with pytest.raises(ValueError, match=r"eval.tp_recall must be a recall in \(0, 1\]"):
        build(EvalConfig, {"tp_recall": float(value)}, "eval")
