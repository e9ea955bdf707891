"""No cache runs planted code: a pickle planted where the GT score cache or the frame cache is read
creates no marker file; a cache entry that is not owned by this user or that anyone can write is not
loaded but rebuilt, with one line on stderr; and the run after the rebuild hits the warm cache."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from score_fixtures import GTTables, make_predictions, make_submission
from streammotp.data import DataConfig, load_frames
from streammotp.evaluation import gtcache
from streammotp.evaluation.splits import scenes_of_split

SYNTH_VERSION, SYNTH_VAL = "v1.0-trainval", "synth_val"


class Plant:
    """Unpickling it creates ``marker`` (what a planted payload would do instead)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return open, (self.marker, "w")


def _untrust(path: Path, how: str) -> None:
    """Make ``path`` writable by everyone (``world_writable``) or another user's (``other_owner``, needs root)."""
    if how == "world_writable":
        path.chmod(0o666)
        return
    if os.getuid() != 0:
        pytest.skip("giving a file to another user needs root")
    os.chown(path, os.getuid() + 4242, -1)


def _identity(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_ino, st.st_mtime_ns


# ---- the GT score cache ----

@pytest.fixture(scope="module")
def scored(synth_dataroot, tmp_path_factory):
    """A tracking submission and a prediction file for the synthetic val split."""
    folder = tmp_path_factory.mktemp("cache_inputs")
    tables = GTTables(synth_dataroot, SYNTH_VERSION)
    scenes = scenes_of_split(synth_dataroot, SYNTH_VERSION, SYNTH_VAL)
    results, preds = folder / "results.json", folder / "predictions.json"
    results.write_text(json.dumps(make_submission(tables, scenes, seed=1, noise=0.2, drop=0.1)))
    preds.write_text(json.dumps(make_predictions(tables, scenes, seed=2)))
    return results, preds


def _score(root: Path, scored, cache: Path | str) -> subprocess.CompletedProcess:
    results, preds = scored
    env = {**os.environ, "STREAMMOTP_SCORE_CACHE": str(cache)}
    return subprocess.run([sys.executable, "-m", "streammotp.evaluation.cli", "--dataroot", str(root), "--version",
                           SYNTH_VERSION, "--split", SYNTH_VAL, "--results", str(results), "--predictions", str(preds),
                           "--json"], capture_output=True, text=True, env=env, timeout=120)


def _cache_file(cache: Path, root: Path) -> Path:
    return gtcache.cache_path(cache, root.resolve(), SYNTH_VERSION, SYNTH_VAL)


def _plant_object_record(path: Path, marker: Path) -> None:
    """A cache file whose first .npy record is an object array (a pickle inside the .npy)."""
    with open(path, "wb") as f:
        np.lib.format.write_array(f, np.array([Plant(marker)], dtype=object), allow_pickle=True)


def test_gt_cache_planted_pickle_runs_nothing_then_warm(synth_dataroot, scored, tmp_path):
    """motp-score as real processes: a pickle where the cache file is read (and where the earlier format's
    was) runs nothing; the rebuilt file serves the next run, with the same metrics."""
    cache, marker = tmp_path / "cache", tmp_path / "marker"
    cache.mkdir(mode=0o700)
    path = _cache_file(cache, synth_dataroot)
    for p in (path, path.with_suffix(".pkl")):
        p.write_bytes(pickle.dumps(Plant(marker)))
    first = _score(synth_dataroot, scored, cache)
    assert first.returncode == 0, first.stderr
    assert not marker.exists(), "the planted pickle ran"
    assert first.stderr.count("\n") == 1 and str(path) in first.stderr and "not loaded" in first.stderr, first.stderr
    stamp = _identity(path)
    second = _score(synth_dataroot, scored, cache)
    assert second.returncode == 0 and second.stderr == "", second.stderr
    assert _identity(path) == stamp, "the run after the rebuild did not use the cache"
    assert json.loads(second.stdout) == json.loads(first.stdout), "the cached GT scores differently"


def _same_gt(a, b) -> None:
    assert a.sample_tokens == b.sample_tokens and a.all_sample_tokens == b.all_sample_tokens
    assert a.sample_timestamp == b.sample_timestamp and a.ann_next == b.ann_next and a.ann_xy == b.ann_xy
    for x, y in zip([s for sc in a.scenes for s in sc.samples], [s for sc in b.scenes for s in sc.samples]):
        assert (x.token, x.timestamp, x.ann, x.instance) == (y.token, y.timestamp, y.ann, y.instance)
        for f in ("ego_xyz", "cls", "xyz"):
            np.testing.assert_array_equal(getattr(x, f), getattr(y, f))
        np.testing.assert_array_equal(x.racks.axes, y.racks.axes)
    for u, v in zip(a.box_futures(), b.box_futures()):
        np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("how", ["npy_object_record", "world_writable", "other_owner", "symlink"])
def test_gt_cache_untrusted_file_is_rebuilt_then_warm(synth_dataroot, tmp_path, monkeypatch, capfd, how):
    from streammotp.evaluation.gt import GroundTruth

    cache, marker = tmp_path / "cache", tmp_path / "marker"
    monkeypatch.setenv("STREAMMOTP_SCORE_CACHE", str(cache))
    gtcache.load_cached(synth_dataroot, SYNTH_VERSION, SYNTH_VAL)
    path = _cache_file(cache, synth_dataroot)
    if how == "npy_object_record":
        with open(path, "wb") as f:  # its first .npy record an object array: a pickle inside the .npy
            np.lib.format.write_array(f, np.array([Plant(marker)], dtype=object), allow_pickle=True)
    elif how in ("world_writable", "other_owner"):
        _untrust(path, how)
    else:
        elsewhere = tmp_path / "elsewhere.arrays"
        path.rename(elsewhere)
        path.symlink_to(elsewhere)
    capfd.readouterr()
    rebuilt = gtcache.load_cached(synth_dataroot, SYNTH_VERSION, SYNTH_VAL)
    err = capfd.readouterr().err
    assert not marker.exists(), "the planted pickle ran"
    assert err.count("\n") == 1 and str(path) in err and "not loaded" in err, err
    st = os.lstat(path)
    assert st.st_uid == os.getuid() and not st.st_mode & 0o002 and not path.is_symlink(), "rebuilt: this user's"
    stamp = _identity(path)
    warm = gtcache.load_cached(synth_dataroot, SYNTH_VERSION, SYNTH_VAL)
    assert capfd.readouterr().err == "" and _identity(path) == stamp, "the load after the rebuild missed the cache"
    plain = GroundTruth.load(synth_dataroot, SYNTH_VERSION, SYNTH_VAL)
    _same_gt(rebuilt, plain)
    _same_gt(warm, plain)


# ---- the frame cache (load_frames, what motp-train calls) ----

def _frames(dataroot: Path, det: Path, cache: Path):
    cfg = DataConfig(dataroot=str(dataroot), version=TINY_VERSION, train_split=TINY_TRAIN, val_split=TINY_VAL,
                     history_len=2, future_len=2)
    return load_frames(cfg, det, cache)


def _plant_non_tensor(td: Path, marker: Path, scratch: Path) -> None:
    """What tensordict writes for a NonTensorData entry holding an object: ``<key>/other.pickle``."""
    from tensordict import NonTensorData, TensorDict

    n = json.loads((td / "meta.json").read_text())["shape"][0]
    TensorDict({"evil": NonTensorData(Plant(marker), batch_size=[n])}, batch_size=[n]).memmap(prefix=str(scratch))
    shutil.copytree(scratch / "evil", td / "evil")
    meta = json.loads((td / "meta.json").read_text())
    meta["evil"] = {"type": "NonTensorData"}
    (td / "meta.json").write_text(json.dumps(meta))


def test_frame_cache_planted_pickle_runs_nothing_then_warm(tiny_dataroot, tiny_gt_det, tmp_path, capfd):  # noqa: F811
    cache, marker = tmp_path / "cache", tmp_path / "marker"
    store = _frames(tiny_dataroot, tiny_gt_det, cache)
    reference = store.frames.clone()
    entry = store.path
    _plant_non_tensor(entry / "td", marker, tmp_path / "scratch")
    assert (entry / "td" / "evil" / "other.pickle").is_file()
    capfd.readouterr()
    store = _frames(tiny_dataroot, tiny_gt_det, cache)
    err = capfd.readouterr().err
    assert not marker.exists(), "the planted pickle ran"
    assert err.count("\n") == 1 and str(entry) in err and "not loaded" in err, err
    assert "evil" not in store.frames.keys()
    stamp = _identity(entry)
    store = _frames(tiny_dataroot, tiny_gt_det, cache)
    assert capfd.readouterr().err == ""
    assert _identity(entry) == stamp, "the run after the rebuild did not use the cache"
    assert store.path == entry and (store.frames == reference).all()


@pytest.mark.parametrize("how", ["world_writable", "other_owner", "planted_file"])
def test_frame_cache_not_owned_or_world_writable_is_rebuilt(tiny_dataroot, tiny_gt_det, tmp_path, capfd, how):  # noqa: F811
    cache = tmp_path / "cache"
    entry = _frames(tiny_dataroot, tiny_gt_det, cache).path
    victim = next(entry.glob("td/**/*.memmap"))
    if how in ("world_writable", "other_owner"):
        _untrust(victim, how)
    else:
        (entry / "td" / "notes.txt").write_text("not written by the cache")
    capfd.readouterr()
    _frames(tiny_dataroot, tiny_gt_det, cache)
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and "not loaded" in err, err
    _frames(tiny_dataroot, tiny_gt_det, cache)
    assert capfd.readouterr().err == ""
