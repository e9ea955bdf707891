"""The one validation of a dataroot's v1.0 tables, shared by the data reader (``motp-data info``, frame
building) and the scorer's GT loader (``motp-score``), so that both refuse the same dataroots.

Every problem raises the caller's error type (``error``) with the file, the record (its token, or its
index when it has none) and the field. numpy and the stdlib only: ``motp-score`` imports it.
"""

from __future__ import annotations

import operator
from collections.abc import Container, Mapping, Sequence
from dataclasses import dataclass
from itertools import chain, repeat
from operator import itemgetter
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.nusc.jsonfile import load_json

FIELDS: dict[str, tuple[str, ...]] = {
    "scene": ("token", "name", "log_token", "first_sample_token", "last_sample_token", "nbr_samples"),
    "sample": ("token", "timestamp", "prev", "next", "scene_token"),
    "sample_data": ("token", "sample_token", "ego_pose_token", "calibrated_sensor_token", "is_key_frame"),
    "ego_pose": ("token", "translation", "rotation"),
    "calibrated_sensor": ("token", "sensor_token"),
    "sensor": ("token", "channel"),
    "category": ("token", "name"),
    "instance": ("token", "category_token"),
    "sample_annotation": ("token", "sample_token", "instance_token", "translation", "size", "rotation",
                          "prev", "next", "num_lidar_pts", "num_radar_pts"),
}
"""The fields of each table that streammotp reads; a record without one of them is refused."""


def read_table(path: Path, name: str, error: type[Exception]) -> list[Any]:
    """The records of the table ``name`` at ``path``: valid JSON and a list, else ``error`` naming the file."""
    records = load_json(path, error, f"table {name!r} is missing")
    if not isinstance(records, list):
        raise error(f"{path}: expected a JSON list of records, got {type(records).__name__}")
    return records


def index_records(path: Path, name: str, records: Sequence[Any], error: type[Exception]) -> dict[str, dict]:
    """token -> record, after checking that every record is an object with the fields ``FIELDS[name]`` and a
    string token that no other record has."""
    need = set(FIELDS[name])
    if not (set(map(type, records)) <= {dict} and all(map(operator.ge, map(dict.keys, records), repeat(need)))):
        for i, rec in enumerate(records):
            if not isinstance(rec, dict):
                raise error(f"{path}: record {i} is not an object")
            if not need.issubset(rec):
                raise error(f"{path}: record {i} (token {rec.get('token')!r}) is missing field "
                            f"{sorted(need - rec.keys())[0]!r}")
    tokens = list(map(itemgetter("token"), records))
    if not set(map(type, tokens)) <= {str}:
        i = next(i for i, t in enumerate(tokens) if type(t) is not str)
        raise error(f"{path}: record {i} field 'token' must be a string, got {tokens[i]!r}")
    out = dict(zip(tokens, records))
    if len(out) != len(records):
        seen: set[str] = set()
        dup = next(t for t in tokens if t in seen or seen.add(t))
        first, second = [i for i, t in enumerate(tokens) if t == dup][:2]
        raise error(f"{path}: record {second} (token {dup!r}) field 'token': duplicate of record {first}")
    return out


def vectors(path: Path, records: Sequence[dict], key: str, n: int, error: type[Exception]) -> np.ndarray:
    """float64 [len(records), n] of field ``key``: lists of ``n`` finite numbers, else ``error`` naming the record."""
    col = list(map(itemgetter(key), records))
    if set(map(type, col)) <= {list} and set(map(len, col)) <= {n}:  # the checks at C speed; then the first bad
        flat = list(chain.from_iterable(col))
        if set(map(type, flat)) <= {float, int}:
            out = _floats(flat)
            if out is not None and np.isfinite(out).all():
                return out.reshape(len(col), n)
    for r in records:
        v = r[key]
        if (not isinstance(v, list) or len(v) != n
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise error(f"{path}: record {r['token']!r} field {key!r} must be a list of {n} numbers, got {v!r}")
        out = _floats(v)
        if out is None or not np.isfinite(out).all():
            raise error(f"{path}: record {r['token']!r} field {key!r} is not finite: {v!r}")
    return np.array(col, dtype=np.float64).reshape(len(col), n)


def _floats(values: list) -> np.ndarray | None:
    """float64 of ``values`` (numbers); None for an integer too large for a float."""
    try:
        return np.array(values, dtype=np.float64)
    except OverflowError:
        return None


def integers(path: Path, records: Sequence[dict], key: str, error: type[Exception]) -> np.ndarray:
    """int64 [len(records)] of field ``key``: non-negative integers (not strings, floats or booleans)."""
    values = list(map(itemgetter(key), records))
    if not (set(map(type, values)) <= {int} and min(values, default=0) >= 0):
        bad = next(r for r, v in zip(records, values) if not (type(v) is int and v >= 0))
        raise error(f"{path}: record {bad['token']!r} field {key!r} must be a non-negative integer, got {bad[key]!r}")
    return np.asarray(values, dtype=np.int64).reshape(len(values))


def check_pointers(path: Path, records: Sequence[dict], key: str, targets: Container[str], what: str,
                   error: type[Exception], *, empty_ok: bool = False) -> None:
    """Every record's field ``key`` is a string token found in ``targets`` (``''`` allowed with ``empty_ok``)."""
    try:
        values = set(map(itemgetter(key), records))
    except TypeError:  # an unhashable value: named below
        values = None
    if values is not None and set(map(type, values)) <= {str}:
        unknown = values.difference(targets) if isinstance(targets, (set, frozenset, dict)) else \
            {v for v in values if v not in targets}
        if empty_ok:
            unknown.discard("")
        if not unknown:
            return
    for r in records:
        v = r[key]
        if type(v) is not str:
            raise error(f"{path}: record {r['token']!r} field {key!r} must be a token (a string), got {v!r}")
        if v not in targets and not (empty_ok and v == ""):
            raise error(f"{path}: record {r['token']!r} field {key!r} points to unknown {what} {v!r}")


@dataclass
class Annotations:
    """The checked numeric fields of sample_annotation records, in the records' order ([A] each)."""

    xyz: np.ndarray  # [A, 3] float64 translation
    wlh: np.ndarray  # [A, 3] float64 size
    rotation: np.ndarray  # [A, 4] float64 quaternion (w, x, y, z)
    points: np.ndarray  # [A] int64 num_lidar_pts + num_radar_pts


def check_annotations(path: Path, index: Mapping[str, dict], samples: Container[str], instances: Container[str],
                      error: type[Exception]) -> Annotations:
    """Check the sample_annotation records of ``index`` (from :func:`index_records`): their ``sample_token``
    and ``instance_token`` point to known records, ``prev`` / ``next`` to a record of ``index`` (or ''), the
    boxes are finite and the point counts integers. Returns the numeric fields as arrays, in ``index`` order."""
    records = list(index.values())
    check_pointers(path, records, "sample_token", samples, "sample", error)
    check_pointers(path, records, "instance_token", instances, "instance", error)
    for link in ("prev", "next"):
        check_pointers(path, records, link, index, "sample_annotation", error, empty_ok=True)
    return Annotations(
        xyz=vectors(path, records, "translation", 3, error), wlh=vectors(path, records, "size", 3, error),
        rotation=vectors(path, records, "rotation", 4, error),
        points=integers(path, records, "num_lidar_pts", error) + integers(path, records, "num_radar_pts", error))
