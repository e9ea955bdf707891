"""The one atomic-write helper: complete files only, the old content kept on failure, no temp left."""

from __future__ import annotations

import json
import os
import stat

import pytest

from streammotp.atomic import atomic_dir, write_atomic, write_json_atomic, write_text_atomic


def test_failed_write_keeps_old_file_and_leaves_no_temp(tmp_path):
    target = write_text_atomic(tmp_path / "a.txt", "old")

    def half(f):
        f.write(b"new, half")
        raise RuntimeError("disk gone")

    with pytest.raises(RuntimeError, match="disk gone"):
        write_atomic(target, half)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_json_and_mode(tmp_path):
    path = write_json_atomic(tmp_path / "k.json", {"x": [1, 2]}, mode=0o600, indent=1)
    assert json.loads(path.read_text()) == {"x": [1, 2]}
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    with pytest.raises(ValueError):
        write_json_atomic(tmp_path / "nan.json", {"x": float("nan")}, allow_nan=False)
    assert not (tmp_path / "nan.json").exists()
    umask = os.umask(0)
    os.umask(umask)
    shared = write_text_atomic(tmp_path / "s.txt", "x", fsync=False)
    assert stat.S_IMODE(shared.stat().st_mode) == 0o666 & ~umask


def test_atomic_dir_appears_whole_or_not_at_all(tmp_path):
    final = tmp_path / "entry"
    with pytest.raises(KeyError):
        with atomic_dir(final) as tmp:
            (tmp / "part").write_text("1")
            raise KeyError("stop")
    assert list(tmp_path.iterdir()) == []
    with atomic_dir(final) as tmp:
        (tmp / "index.json").write_text("{}")
    assert [p.name for p in tmp_path.iterdir()] == ["entry"] and (final / "index.json").read_text() == "{}"
