"""Fast reading of a prediction file: its ``modes`` arrays (90 % of the bytes) parsed as one flat list.

A prediction file is mostly ``"modes": [[[x, y], ...], ...]`` arrays; a JSON parser builds a Python
list for every point, which costs far more than reading the numbers. Here each ``modes`` array's text
is cut out of the document and replaced by a reference string, the small rest is parsed by orjson,
and all cut-out numbers are parsed at once by orjson as one flat list. The result equals
``json.load`` of the file except that every ``modes`` value is a float64 array ``[k, horizon, 2]``.

Validation is as strict as a JSON parser's plus the shape: the brackets and commas of every cut-out
array must be exactly those of a ``[k][horizon][2]`` nesting (``meta.k``, ``meta.horizon``) and every
item between them one JSON number (orjson checks that). Anything else (NaN, other shapes, odd
nesting, no orjson, a ``modes`` key outside the entries) takes the plain path: the whole file parsed
as usual, so the validation in :func:`~streammotp.evaluation.prediction.parse_predictions` names the
first bad entry.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.evaluation.submission import SubmissionError, load_json

try:
    import orjson as _orjson
except ImportError:  # optional
    _orjson = None

_KEY = b'"modes"'
_VALUE_START = re.compile(rb"\s*:\s*\[")
_REF = "\x00modes#"
_NUMBER_CHARS = b"0123456789.-+eE \t\r\n"
_BRACKETS_TO_SPACE = bytes.maketrans(b"[]", b"  ")


def read_prediction_json(path: str | Path) -> dict[str, Any]:
    """The prediction file at ``path``, with ``modes`` as float64 arrays when the fast path applies."""
    path = Path(path)
    if not path.is_file():
        raise SubmissionError(f"{path}: no such file")
    fast = _read_fast(path.read_bytes())
    return fast if fast is not None else load_json(path)


def _read_fast(data: bytes) -> dict[str, Any] | None:
    if _orjson is None:
        return None
    view = memoryview(data)
    parts, spans, pos = [], [], 0
    find, rfind = data.find, data.rfind
    n_key = len(_KEY)
    while True:
        i = find(_KEY, pos)
        if i < 0:
            break
        i += n_key
        if data[i:i + 3] == b": [":
            start = i + 2
        else:
            m = _VALUE_START.match(data, i)
            if m is None:
                return None
            start = m.end() - 1
        q = find(b'"', start)
        c = find(b"}", start, q if q >= 0 else len(data))
        end = c if c >= 0 else q
        if end < 0:
            return None
        stop = rfind(b"]", start, end) + 1
        if stop <= start:
            return None
        parts.append(view[pos:start])
        parts.append(b'"\\u0000modes#%d"' % len(spans))
        spans.append(view[start:stop])
        pos = stop
    parts.append(view[pos:])
    try:
        doc = _orjson.loads(b"".join(parts))
    except _orjson.JSONDecodeError:
        return None
    meta = doc.get("meta") if isinstance(doc, dict) else None
    results = doc.get("results") if isinstance(doc, dict) else None
    if not isinstance(meta, dict) or not isinstance(results, dict):
        return None
    K, T = meta.get("k"), meta.get("horizon")
    if type(K) is not int or type(T) is not int or K < 1 or T < 1:
        return None
    modes = _parse_spans(spans, K, T)
    if modes is None:
        return None
    n = 0
    for entries in results.values():
        if not isinstance(entries, list):
            return None
        for e in entries:
            if isinstance(e, dict) and "modes" in e:
                if e["modes"] != f"{_REF}{n}":
                    return None
                e["modes"] = modes[n]
                n += 1
    return doc if n == len(spans) else None


def _parse_spans(spans: list[bytes], K: int, T: int) -> np.ndarray | None:
    """The cut-out arrays as [n, K, T, 2], or None unless each is exactly a [K][T][2] nesting of numbers."""
    joined = b",".join(spans)
    one = b"[" + b",".join([b"[" + b",".join([b"[,]"] * T) + b"]"] * K) + b"]"
    if joined.translate(None, _NUMBER_CHARS) != b",".join([one] * len(spans)):
        return None
    try:
        flat = _orjson.loads(b"[" + joined.translate(_BRACKETS_TO_SPACE) + b"]")
    except _orjson.JSONDecodeError:
        return None
    if len(flat) != len(spans) * K * T * 2:
        return None
    try:
        arr = np.array(flat, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return None
    return arr.reshape(len(spans), K, T, 2)
