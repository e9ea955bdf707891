"""sample_annotation.json read per split (evaluation.annotation_table): the same entries as parsing the
whole table and filtering it, on real and synthetic tables and on shapes the fast cut must refuse; and
the GT build's errors on inconsistent tables."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from streammotp.evaluation.annotation_table import _cut, read_split_annotations
from streammotp.evaluation.gt import DatarootError, GroundTruth
from streammotp.evaluation.jsonio import read_json
from streammotp.evaluation.splits import scenes_of_split


def _check_table(folder, fraction: int) -> None:
    table = read_json(folder / "sample_annotation.json")
    samples = read_json(folder / "sample.json")
    wanted = {s["token"] for s in samples[::fraction]}
    fast = _cut((folder / "sample_annotation.json").read_bytes(), wanted, {s["token"] for s in samples})
    assert fast is not None, "the fast path should apply to a devkit-format table"
    assert fast == [a for a in table if a["sample_token"] in wanted]


@pytest.mark.shared
@pytest.mark.synthetic_twin("test_synthetic_table")
def test_real_mini_table(mini_dataroot):
    _check_table(mini_dataroot / "v1.0-mini", 3)


def test_synthetic_table(synth_dataroot):
    _check_table(synth_dataroot / "v1.0-trainval", 4)


@pytest.mark.parametrize("rows", [
    [{"token": "a", "sample_token": "s1", "x": {"nested": 1}}, {"token": "c", "sample_token": "s2"}],
    [{"token": "b{", "sample_token": "s1", "name": "}"}, {"token": "c", "sample_token": "s2"}],
    [{"token": "a", "name": "x}y", "sample_token": "s1"}],
])
def test_odd_shapes_give_the_same_entries(tmp_path, rows):
    """Nested objects and braces inside strings: the cut refuses them (None: the caller parses the whole
    table) or is exact."""
    path = tmp_path / "sample_annotation.json"
    path.write_text(json.dumps(rows, indent=1))
    wanted = {"s1"}
    got = read_split_annotations(path, wanted, {"s1", "s2"})
    assert got is None or got == [r for r in rows if r["sample_token"] in wanted]


@pytest.mark.parametrize("text", [
    '[{"token": "a", "sample_token": "\\u0073\\u0031"}, {"token": "b", "sample_token": "s1"}]',  # escaped
    '[{"token": "a", "sample_token": "s22"}, {"token": "b", "sample_token": "s1"}, {"token": "c", "sample_token": ""}]',
    '[{"token": "sample_token", "sample_token": "s1"}, {"token": "b", "sample_token": "s2"}]',  # the key as a value
    '[{"token": "a", "sample_token": "s2", "sample_token": "s1"}, {"token": "b", "sample_token": "s1"}]',  # twice
    '[{"token": "a", "sample_token": "s1"}, {"token": "b"}, {"token": "c", "sample_token": "s1"}]',  # one without
    '[\n{\n"token": "a",\n"sample_token" :\t"s1"\n}\n]',
    '[]',
])
def test_token_texts_give_the_same_entries(tmp_path, text):
    """Escapes, tokens of other lengths, the key as a value, a key twice in an entry, an entry without it,
    whitespace: the same entries as the whole table parsed and filtered, or None (the caller's plain path)."""
    path = tmp_path / "sample_annotation.json"
    path.write_text(text)
    for wanted in ({"s1"}, {"s2", "s1"}, set()):
        got = read_split_annotations(path, wanted, {"s1", "s2"})
        assert got is None or got == [r for r in read_json(path) if r.get("sample_token") in wanted]
    if text.startswith("[\n"):
        assert read_split_annotations(path, {"s1"}, {"s1", "s2"}) == read_json(path), "whitespace needs no plain path"


def test_an_entry_of_an_unknown_sample_leaves_the_cut_to_the_plain_path(tmp_path):
    """The cut cannot name the record of a sample_token that points nowhere: it steps aside."""
    path = tmp_path / "sample_annotation.json"
    path.write_text('[{"token": "a", "sample_token": "s1"}, {"token": "b", "sample_token": "s9"}]')
    assert read_split_annotations(path, {"s1"}, {"s1", "s2", "s9"}) == [{"token": "a", "sample_token": "s1"}]
    assert read_split_annotations(path, {"s1"}, {"s1", "s2"}) is None


def _broken_copy(src, dst, table: str, edit) -> None:
    """``src``'s table folder copied to ``dst`` with ``edit(rows)`` applied to ``table``."""
    shutil.copytree(src / "v1.0-trainval", dst / "v1.0-trainval")
    path = dst / "v1.0-trainval" / f"{table}.json"
    rows = read_json(path)
    edit(rows)
    path.write_text(json.dumps(rows))


def test_inconsistent_tables_name_the_bad_token(synth_dataroot, tmp_path):
    """An annotation of an unknown instance, an instance of an unknown category, a broken sample chain:
    a DatarootError naming the token (not a bare KeyError from inside the GT build)."""
    anns = read_json(synth_dataroot / "v1.0-trainval" / "sample_annotation.json")
    scenes = read_json(synth_dataroot / "v1.0-trainval" / "scene.json")
    samples = {s["token"]: s for s in read_json(synth_dataroot / "v1.0-trainval" / "sample.json")}
    val = next(s for s in scenes if s["name"] in scenes_of_split(synth_dataroot, "v1.0-trainval", "synth_val"))
    ann = next(a for a in anns if samples[a["sample_token"]]["scene_token"] == val["token"])
    cases = [
        ("sample_annotation", lambda rows: next(r for r in rows if r["token"] == ann["token"]).update(
            instance_token="nosuchinstance"), f"record {ann['token']!r} field 'instance_token' points to unknown instance 'nosuchinstance'"),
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
