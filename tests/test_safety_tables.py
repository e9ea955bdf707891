"""A JSON file nested too deeply for the parser is refused as invalid JSON, not a RecursionError."""

from __future__ import annotations


import pytest

from data_fixtures import TINY_VAL, TINY_VERSION, tiny_dataroot  # noqa: F401
from streammotp.evaluation.cli import main as motp_score

DEEP = "[" * 200_000 + "]" * 200_000


def test_deeply_nested_submission_is_refused(tiny_dataroot, tmp_path, capsys, monkeypatch):  # noqa: F811
    monkeypatch.setenv("STREAMMOTP_SCORE_CACHE", "off")
    results = tmp_path / "deep.json"
    results.write_text(DEEP)
    rc = motp_score(["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--split", TINY_VAL,
                     "--results", str(results)])
    err = capsys.readouterr().err
    assert rc == 2 and str(results) in err and "not valid JSON" in err, err
