"""``sample_annotation.json`` read for one split: only the entries of the split's samples are parsed.

The table is 95 % of a dataroot's bytes (62 MB for 50 synthetic scenes, ~1 GB for trainval) and a
split needs a fraction of it (val: ~1/5), so parsing all of it is most of a cold scoring run. The
entries are flat objects (no nested object: lists of numbers and strings only, in nuScenes and here),
so each wanted entry is cut out of the text at the braces around its ``"sample_token"`` (found by a
C-speed search), and only those are parsed. A cut that is not the whole object (a nested object, a
brace inside a string) is not valid JSON or not an object of a wanted sample: orjson refuses it or the
check after parsing does, and the plain path runs: the whole file parsed, then filtered (also without
orjson or with an escaped token). Both give the same list; other samples' entries are not validated.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from streammotp.evaluation.jsonio import orjson as _orjson
from streammotp.evaluation.jsonio import read_json

_SAMPLE_TOKEN = re.compile(rb'"sample_token"\s*:\s*"([^"\\]*)"')
_LIST_START = re.compile(rb"\s*\[")


def read_split_annotations(path: str | Path, sample_tokens: set[str]) -> list[dict[str, Any]]:
    """Entries of the annotation table at ``path`` whose ``sample_token`` is in ``sample_tokens``, in file order."""
    path = Path(path)
    data = path.read_bytes()
    fast = _cut(data, sample_tokens)
    if fast is not None:
        return fast
    table = read_json(path)
    return [a for a in table if isinstance(a, dict) and a.get("sample_token") in sample_tokens]


def _cut(data: bytes, sample_tokens: set[str]) -> list[dict[str, Any]] | None:
    if _orjson is None or not _LIST_START.match(data):
        return None
    wanted = {t.encode() for t in sample_tokens}
    find, rfind = data.find, data.rfind
    parts, last_end = [], -1
    for m in _SAMPLE_TOKEN.finditer(data):
        if m.group(1) not in wanted:
            continue
        start = rfind(b"{", 0, m.start())
        end = find(b"}", m.end())
        if start <= last_end or end < 0:
            return None  # two sample tokens in one object, or no closing brace
        parts.append(data[start:end + 1])
        last_end = end
    try:
        entries = _orjson.loads(b"[" + b",".join(parts) + b"]")
    except _orjson.JSONDecodeError:
        return None
    if any(not isinstance(e, dict) or e.get("sample_token") not in sample_tokens for e in entries):
        return None
    return entries
