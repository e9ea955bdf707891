"""Fast reading of a prediction file: its ``modes`` arrays (90 % of the bytes) parsed only where scoring reads them.

A prediction file is mostly ``"modes": [[[x, y], ...], ...]`` arrays; a JSON parser builds a Python
list for every point, which costs far more than the numbers. Here each ``modes`` array's text is cut
out of the document and replaced by a reference string; the small rest is parsed by orjson. The cut
texts (:class:`ModeTexts`) are parsed on demand as one flat orjson list per call: scoring needs every
mode of the matched pairs and the top mode of the others (tc), about 40 % of the numbers.

Validation: every cut text must have exactly the brackets and commas of a ``[k][horizon][2]``
nesting (``meta.k``, ``meta.horizon``) and only number characters between them (so NaN, Infinity,
strings, other shapes are seen at once); anything else (or no orjson, or a ``modes`` key outside the
entries) takes the plain path, the whole file parsed as usual, so that
:func:`~streammotp.evaluation.prediction.parse_predictions` names the first bad entry. The numbers
themselves are checked by orjson when parsed: a malformed number (``1.2.3``) in a mode that scoring
reads is a :class:`SubmissionError` naming the entry; one in a mode no metric reads goes unnoticed
(reading ``PredictionFile.modes`` parses, and so checks, all of them).
"""

from __future__ import annotations

import re
from array import array
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.evaluation.jsonio import orjson as _orjson
from streammotp.evaluation.submission import SubmissionError, load_json

_KEY = b'"modes"'
_VALUE_START = re.compile(rb"\s*:\s*\[")
_REF = "\x00modes#"
_NUMBER_CHARS = b"0123456789.-+eE \t\r\n"
_BRACKETS_TO_SPACE = bytes.maketrans(b"[]", b"  ")


class ModeTexts:
    """The ``modes`` arrays of a prediction file, checked for their nesting and characters, parsed on demand.

    Scoring reads every mode only of the matched pairs and the top mode of the others (tc), ~40 % of
    the numbers; :meth:`parse` and :meth:`parse_mode` parse just those (orjson, one flat list per call).
    ``spans[i]`` is the byte span of reference ``i`` in ``data`` (the file's bytes, named ``source``).
    """

    def __init__(self, data: bytes, spans: list[tuple[int, int]], source: str, k: int, horizon: int):
        self.data, self.spans, self.source, self.k, self.horizon = data, spans, source, k, horizon

    def parse(self, refs: list[int]) -> np.ndarray:
        """Every mode of the given references: [n, k, horizon, 2]."""
        view, spans = memoryview(self.data), self.spans
        texts = [view[slice(*spans[r])] for r in refs]
        return self._numbers(texts, refs, self.k * self.horizon * 2).reshape(len(refs), self.k, self.horizon, 2)

    def parse_mode(self, refs: list[int], mode: list[int]) -> np.ndarray:
        """Mode ``mode[j]`` of reference ``refs[j]``: [n, horizon, 2]. A reference's text split at ``]]`` has
        mode m as its m-th piece (the nesting is checked) unless whitespace parts some inner mode end's
        brackets (then it is not k + 1 pieces): those references are parsed whole."""
        data, spans, k = self.data, self.spans, self.k
        texts, split = [], []
        for r, m in zip(refs, mode):
            pieces = data[slice(*spans[r])].split(b"]]")
            split.append(len(pieces) == k + 1)
            if split[-1]:
                texts.append(pieces[m].lstrip(b" \t\r\n,"))
        ok = np.array(split, dtype=bool)
        out = np.empty((len(refs), self.horizon, 2))
        out[ok] = self._numbers(texts, [r for r, o in zip(refs, split) if o], self.horizon * 2).reshape(
            -1, self.horizon, 2)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            out[bad] = self.parse([refs[j] for j in bad])[np.arange(len(bad)), np.asarray(mode)[bad]]
        return out

    def _numbers(self, texts: list, refs: list[int], per_text: int) -> np.ndarray:
        """The numbers of ``texts`` (one per reference) as one flat float64 array of ``per_text`` each; a
        :class:`SubmissionError` naming the first reference with a malformed or non-finite number."""
        try:
            flat = _orjson.loads(b"[" + b",".join(texts).translate(_BRACKETS_TO_SPACE) + b"]")
            arr = np.frombuffer(array("d", flat), dtype=np.float64)
            if arr.shape != (len(texts) * per_text,) or not np.isfinite(arr).all():
                raise ValueError
        except (_orjson.JSONDecodeError, TypeError, ValueError, OverflowError):
            for r in refs:
                try:
                    one = np.array(_orjson.loads(b"[" + self._text(r).translate(_BRACKETS_TO_SPACE) + b"]"),
                                   dtype=np.float64)
                except (_orjson.JSONDecodeError, TypeError, ValueError, OverflowError):
                    raise SubmissionError(f"{self._where(r)}: modes has a malformed number") from None
                if not np.isfinite(one).all():
                    raise SubmissionError(f"{self._where(r)}: modes has NaN or infinite values")
            raise SubmissionError(f"{self._where(refs[0])}: malformed modes") from None
        return arr

    def _text(self, r: int) -> bytes:
        return self.data[slice(*self.spans[r])]

    def _where(self, r: int) -> str:
        """The entry of reference ``r``, for an error message (the cut document is made again: only then)."""
        return ref_entry(_orjson.loads(cut_modes(self.data)[0]), r, self.source)


def read_prediction_json(path: str | Path) -> tuple[dict[str, Any], ModeTexts | None]:
    """The prediction file at ``path`` and, when the fast path applies, its :class:`ModeTexts`: then every
    entry's ``modes`` is a reference string (:func:`ref_index`) into them; else the plain parse and None."""
    path = Path(path)
    if not path.is_file():
        raise SubmissionError(f"{path}: no such file")
    fast = _read_fast(path.read_bytes(), str(path))
    return fast if fast is not None else (load_json(path), None)


def _read_fast(data: bytes, source: str) -> tuple[dict[str, Any], ModeTexts] | None:
    cut = read_cut(data, source)
    return None if cut is None else cut[1:]


def read_cut(data: bytes, source: str) -> tuple[bytes, dict[str, Any], ModeTexts] | None:
    """The fast read of the prediction file bytes ``data``: the cut text (:func:`cut_modes`), its parse and
    the checked :class:`ModeTexts`; None where the fast path does not apply (see the module docstring)."""
    cut = cut_modes(data)
    if cut is None:
        return None
    skeleton, spans = cut
    try:
        doc = _orjson.loads(skeleton)
    except _orjson.JSONDecodeError:
        return None
    shape = ref_shape(doc, len(spans))
    if shape is None:
        return None
    K, T = shape
    view = memoryview(data)
    one = b"[" + b",".join([b"[" + b",".join([b"[,]"] * T) + b"]"] * K) + b"]"
    joined = b",".join([view[a:b] for a, b in spans])
    if joined.translate(None, _NUMBER_CHARS) != b",".join([one] * len(spans)):
        return None
    return skeleton, doc, ModeTexts(data, spans, source, K, T)


def cut_modes(data: bytes) -> tuple[bytes, list[tuple[int, int]]] | None:
    """The document with every ``modes`` array's text replaced by reference ``i`` (a JSON string), and the
    (start, stop) byte span of each cut text; None when a ``modes`` value is not an array or orjson is missing."""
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
        spans.append((start, stop))
        pos = stop
    parts.append(view[pos:])
    return b"".join(parts), spans


def ref_shape(doc: object, n_refs: int) -> tuple[int, int] | None:
    """``(meta.k, meta.horizon)`` of a cut document (:func:`cut_modes`) whose entries' ``modes`` are exactly
    the references ``0 .. n_refs-1`` in file order, and no reference elsewhere; else None."""
    meta = doc.get("meta") if isinstance(doc, dict) else None
    results = doc.get("results") if isinstance(doc, dict) else None
    if not isinstance(meta, dict) or not isinstance(results, dict):
        return None
    K, T = meta.get("k"), meta.get("horizon")
    if type(K) is not int or type(T) is not int or K < 1 or T < 1:
        return None
    n = 0
    for entries in results.values():
        if not isinstance(entries, list):
            return None
        for e in entries:
            if isinstance(e, dict) and "modes" in e:
                if e["modes"] != f"{_REF}{n}":
                    return None
                n += 1
    return (K, T) if n == n_refs else None


def ref_entry(doc: dict[str, Any], ref: int, source: str) -> str:
    """Which entry of the cut document ``doc`` holds reference ``ref`` (its ``modes``), for error messages."""
    n = 0
    for token, entries in doc["results"].items():
        for i, e in enumerate(entries):
            if isinstance(e, dict) and "modes" in e:
                if n == ref:
                    return f"{source}: sample {token!r} entry {i}"
                n += 1
    return f"{source}: modes #{ref}"
