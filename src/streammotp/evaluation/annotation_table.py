"""``sample_annotation.json`` read for one split: only the entries of the split's samples are parsed.

The table is 95 % of a dataroot's bytes (62 MB for 50 synthetic scenes, ~1 GB for trainval) and a
split needs a fraction of it (val: ~1/5), so parsing all of it is most of a cold scoring run. The
file is mapped, not read (tables are replaced by rename, as ``motp-data synth`` writes them, not
truncated in place while scored), and searched once for its ``"sample_token"`` keys (C speed); the tokens
after them are read and looked up in arrays, not one by one. The entries are flat objects (lists of
numbers and strings only, in nuScenes and here) and a split's entries come in long runs (a scene's
instances are listed together), so each run of wanted entries is cut out of the text from the brace
before its first ``"sample_token"`` to the brace after its last, and only those runs are parsed.

Anything the cut cannot vouch for is left to the caller's plain path (the whole table parsed and
checked, then filtered): a key not followed by ``: "``, a sample token of another length than the
split's or that is no known sample (the plain path's check names its record), a text that does not
begin and end as a list of objects (a truncated or otherwise broken file), a cut that is not valid
JSON (a nested object, a brace inside a string) or whose entries are not exactly the runs' (orjson
refuses it, or the check after parsing does), no orjson. Both paths give the same list; other samples'
entries are not parsed.
"""

from __future__ import annotations

import contextlib
import mmap
import re
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.evaluation.jsonio import orjson as _orjson

_KEY = b'"sample_token"'
_KEY_AT = re.compile(re.escape(_KEY))
_LIST_START = re.compile(rb"\s*\[\s*\{")  # a list of objects, begun and ended (not a truncated or nested file)
_LIST_END = re.compile(rb"\}\s*\]\s*\Z")
_WHITESPACE = np.zeros(256, dtype=bool)
_WHITESPACE[list(b" \t\r\n")] = True
_PREFIX = 8  # bytes of a token packed into one uint64 for the first lookup


def read_split_annotations(path: str | Path, sample_tokens: set[str],
                           known: Collection[str]) -> list[dict[str, Any]] | None:
    """Entries of the annotation table at ``path`` whose ``sample_token`` is in ``sample_tokens``, in file order,
    when every entry's ``sample_token`` is in ``known``; None where the cut cannot vouch for that."""
    path = Path(path)
    with open(path, "rb") as f:
        try:
            data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except (ValueError, OSError):  # an empty file, or one that cannot be mapped
            data = f.read()
    try:
        return _cut(data, sample_tokens, known)
    finally:
        if isinstance(data, mmap.mmap):
            with contextlib.suppress(BufferError):  # still viewed by an error's frame: closed when that is freed
                data.close()


def _cut(data: bytes | mmap.mmap, sample_tokens: set[str], known: Collection[str]) -> list[dict[str, Any]] | None:
    """The wanted entries of the table text ``data`` from its cut runs, or None where the plain path must run."""
    if _orjson is None or not _LIST_START.match(data) or not _LIST_END.search(data[-64:]):
        return None
    wanted = sorted({t.encode() for t in sample_tokens})
    every = sorted({t.encode() for t in known})
    width = len(every[0]) if every else 0
    if not width or any(len(t) != width or b'"' in t or b"\\" in t for t in every):
        return None
    if not wanted:
        return None
    key = np.array([m.end() for m in _KEY_AT.finditer(data)], dtype=np.int64)
    text = np.frombuffer(data, dtype=np.uint8)
    start = _value_start(text, key)
    if start is None:
        return None  # a key that is no key: the whole table decides
    same = (text[np.minimum(start + width, len(text) - 1)] == ord('"')) & (start + width < len(text))
    if not same.all() or len(_wanted_rows(text, start, width, np.array(every))) != len(start):
        return None  # a token of another length, or one that is no known sample: the plain path names it
    hit = _wanted_rows(text, start, width, np.array(wanted))
    del text  # the map closes only when no array views it
    if not len(hit):
        return []
    breaks = np.flatnonzero(np.diff(hit) != 1)
    firsts, lasts = hit[np.r_[0, breaks + 1]].tolist(), hit[np.r_[breaks, len(hit) - 1]].tolist()
    at = (key - len(_KEY)).tolist()
    find, rfind = data.find, data.rfind
    runs = []
    for a, b in zip(firsts, lasts):
        lo = rfind(b"{", at[a - 1] if a else 0, at[a])  # the entry's own brace: after the key before it
        hi = find(b"}", at[b])
        if lo < 0 or hi < 0:
            return None
        runs.append(data[lo:hi + 1])
    try:
        entries = _orjson.loads(b"[" + b",".join(runs) + b"]")
    except _orjson.JSONDecodeError:
        return None
    expected = [data[s:s + width].decode() for s in start[hit].tolist()]
    try:
        if len(entries) != len(hit) or [e["sample_token"] for e in entries] != expected:
            return None
    except (TypeError, KeyError):
        return None
    return entries


def _value_start(text: np.ndarray, key_end: np.ndarray) -> np.ndarray | None:
    """Where each key's string value starts (after ``:`` and ``"``, whitespace allowed around ``:``); None
    if any key is not followed by that."""
    pos, last = key_end, len(text) - 1
    for expect in b':"':
        while True:
            c = text[np.minimum(pos, last)]
            blank = _WHITESPACE[c]
            if not blank.any():
                break
            pos = pos + blank
        if (c != expect).any() or (pos >= last).any():
            return None
        pos = pos + 1
    return pos


def _wanted_rows(text: np.ndarray, start: np.ndarray, width: int, wanted: np.ndarray) -> np.ndarray:
    """Indices of the tokens ``text[start[i]:start[i] + width]`` that are in ``wanted`` (sorted bytes array):
    first by their leading bytes packed into a uint64, then whole for the few that pass; [hits] ascending."""
    n = min(_PREFIX, width)
    packed = np.zeros(len(start), dtype=np.uint64)
    want_packed = np.zeros(len(wanted), dtype=np.uint64)
    want_bytes = wanted.view(np.uint8).reshape(len(wanted), width)
    for j in range(n):
        packed |= text[start + j].astype(np.uint64) << np.uint64(8 * j)
        want_packed |= want_bytes[:, j].astype(np.uint64) << np.uint64(8 * j)
    want_packed = np.unique(want_packed)
    pick = np.searchsorted(want_packed, packed).clip(max=len(want_packed) - 1)
    cand = np.flatnonzero(want_packed[pick] == packed)
    tokens = np.ascontiguousarray(text[start[cand, None] + np.arange(width)]).view(wanted.dtype).ravel()
    pick = np.searchsorted(wanted, tokens).clip(max=len(wanted) - 1)
    return cand[wanted[pick] == tokens]
