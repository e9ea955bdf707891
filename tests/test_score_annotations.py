"""The GT build's errors on inconsistent tables name the file, record and field."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from streammotp.evaluation.gt import DatarootError, GroundTruth
from streammotp.evaluation.jsonio import read_json
from streammotp.evaluation.splits import scenes_of_split


def _broken_copy(src, dst, table: str, edit) -> None:
    """``src``'s table folder copied to ``dst`` with ``edit(rows)`` applied to ``table``."""
    shutil.copytree(src / "v1.0-trainval", dst / "v1.0-trainval")
    path = dst / "v1.0-trainval" / f"{table}.json"
    rows = read_json(path)
    edit(rows)
    path.write_text(json.dumps(rows))


def test_inconsistent_tables_name_the_bad_token(synth_dataroot, tmp_path):
    """An annotation of an unknown instance, one of another split pointing to an unknown sample (the whole
    table is then checked), an instance of an unknown category, a broken sample chain: a DatarootError naming
    the token (not a bare KeyError from inside the GT build)."""
    anns = read_json(synth_dataroot / "v1.0-trainval" / "sample_annotation.json")
    scenes = read_json(synth_dataroot / "v1.0-trainval" / "scene.json")
    samples = {s["token"]: s for s in read_json(synth_dataroot / "v1.0-trainval" / "sample.json")}
    val = next(s for s in scenes if s["name"] in scenes_of_split(synth_dataroot, "v1.0-trainval", "synth_val"))
    ann = next(a for a in anns if samples[a["sample_token"]]["scene_token"] == val["token"])
    other = next(a for a in anns if samples[a["sample_token"]]["scene_token"] != val["token"])
    cases = [
        ("sample_annotation", lambda rows: next(r for r in rows if r["token"] == ann["token"]).update(
            instance_token="nosuchinstance"), f"record {ann['token']!r} field 'instance_token' points to unknown instance 'nosuchinstance'"),
        ("sample_annotation", lambda rows: next(r for r in rows if r["token"] == other["token"]).update(
            sample_token="nosuchsample"), f"record {other['token']!r} field 'sample_token' points to unknown sample 'nosuchsample'"),
        ("instance", lambda rows: rows[0].update(category_token="nosuchcategory"),
         "unknown category_token 'nosuchcategory'"),
        ("sample", lambda rows: next(r for r in rows if r["token"] == val["first_sample_token"]).update(next=""),
         f"scene {val['name']}: sample chain ends before last_sample_token"),
    ]
    for i, (table, edit, message) in enumerate(cases):
        root = tmp_path / str(i)
        _broken_copy(synth_dataroot, root, table, edit)
        with pytest.raises(DatarootError, match=re.escape(message)):
            GroundTruth.load(root, "v1.0-trainval", "synth_val")
