"""The binary companion ("side-car") of a prediction file: its entries as arrays, so scoring parses no JSON.

``predictions.json`` stays the canonical file (docs/design.md, 'File formats'); ``predictions.json.sidecar`` beside
it is an optional accelerator written by :func:`write_prediction_file` (motp-eval's writer). It is
``.npy`` records (``numpy.lib.format``, read with ``allow_pickle=False``) back to back, in this order
(not an ``.npz``: a zip member is read through a CRC check and a copy, a plain record straight into its
array):

- ``format`` int64 scalar (:data:`FORMAT`);
- ``json_size`` int64 scalar (a cheap first check) and ``json_sha256`` uint8 [32]: SHA-256 of the exact
  JSON bytes it describes (SHA-256 rather than BLAKE2b: ~1.2 GB/s here with SHA-NI against ~0.55 GB/s);
- ``head`` uint8 [bytes], JSON: ``{"meta": <the file's meta>, "samples": [[sample_token, entries], ...],
  "ids": [tracking_id, ...]}``, samples in file order and the N entries' ids in file order;
- ``cls`` int64 [N] (tracking class index), ``score`` float64 [N], ``xy`` float64 [N, 2] (translation),
  ``probs`` float64 [N, K] and ``modes`` float64 [N, K, T, 2], entries in file order.

The arrays are what the JSON reader makes of the entries (:mod:`.prediction_columns`, its modes parsed from
the JSON's own text by :mod:`.prediction_json`), checked the same way when the companion is written, so
values are identical with and without it; what depends on the split (which samples are scored, the token
rules) is checked when it is read. A companion is written only where the JSON-only fast reader applies
and every entry (of any sample) passes those checks.

A companion is used only when readable, of this format and its digest equals the JSON file's; else it
is ignored with one line on stderr and the JSON is read. The JSON is hashed in a background thread
(:class:`JsonDigest`: SHA-256 releases the GIL) while the records are read, or while the caller loads
the GT (:func:`~streammotp.evaluation.api.score` starts it first). The companion is trusted as the
writer's output: the digest proves it belongs to *this* JSON, not that its arrays are the JSON's values
(anyone can write a companion with the right digest). To score files of unknown origin, pass
``use_sidecar=False`` (``motp-score --no-sidecar``) or delete the companions.
``python -m streammotp.evaluation.sidecar_cli P.json`` adds one to an existing file.
"""

from __future__ import annotations

import hashlib
import json
import mmap
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.atomic import write_atomic
from streammotp.evaluation.jsonio import orjson as _orjson
from streammotp.evaluation.prediction_columns import check_meta, entry_arrays, track_codes
from streammotp.evaluation.prediction_json import read_cut
from streammotp.evaluation.submission import MAX_BOXES_PER_SAMPLE, SubmissionError
from streammotp.nusc.classes import TRACKING_CLASSES

SUFFIX = ".sidecar"
FORMAT = 2  # 2: .npy records of the entries' columns (1: an .npz of the JSON skeleton and the modes)
_CHUNK = 2048
_KEYS = ("format", "json_size", "json_sha256", "head", "cls", "score", "xy", "probs", "modes")


class ModeArray:
    """Parsed ``modes`` of every reference, [N, K, T, 2] float64, with :class:`ModeTexts`' interface."""

    def __init__(self, modes: np.ndarray):
        self.modes = modes
        self.k, self.horizon = int(modes.shape[1]), int(modes.shape[2])

    def parse(self, refs) -> np.ndarray:
        """[n, K, T, 2] modes of the given references (ints)."""
        return self.modes[refs]

    def parse_mode(self, refs, mode) -> np.ndarray:
        """[n, T, 2] mode ``mode[j]`` of reference ``refs[j]``."""
        return self.modes[refs, mode]


def sidecar_path(path: str | Path) -> Path:
    """Where the companion of the prediction file at ``path`` lives."""
    path = Path(path)
    return path.with_name(path.name + SUFFIX)


class JsonDigest:
    """SHA-256 of a file, computed in a background thread from the moment it is made; :meth:`value` waits
    for it (and raises the OSError met reading the file). The file is hashed through one memory map, so
    the thread holds the GIL only to start and finish."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._value: bytes | OSError | None = None
        self._thread = threading.Thread(target=self._run, name="json-sha256", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            with open(self.path, "rb") as f:
                try:
                    view = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
                except ValueError:  # an empty file cannot be mapped
                    view = f.read()
                try:
                    self._value = hashlib.sha256(view).digest()
                finally:
                    if isinstance(view, mmap.mmap):
                        view.close()
        except OSError as e:
            self._value = e

    def value(self) -> bytes:
        self._thread.join()
        if isinstance(self._value, OSError):
            raise self._value
        return self._value


def digest_ahead(path: str | Path) -> JsonDigest | None:
    """The :class:`JsonDigest` of the prediction file at ``path`` started now, where it has a companion to
    check (else None): for a caller with other work before :func:`read_sidecar`."""
    path = Path(path)
    return JsonDigest(path) if _orjson is not None and sidecar_path(path).is_file() and path.is_file() else None


def read_records(side: str | Path) -> dict[str, np.ndarray]:
    """The arrays of the companion file ``side`` by name; ValueError (or EOFError) if it is not exactly
    the :data:`_KEYS` records."""
    with open(side, "rb") as f:
        arrays = {key: np.lib.format.read_array(f, allow_pickle=False) for key in _KEYS}
        if f.read(1):
            raise ValueError(f"bytes after its {len(_KEYS)} records")
    return arrays


def write_records(f, arrays: dict[str, np.ndarray]) -> None:
    """The :data:`_KEYS` arrays of a companion into the open binary file ``f``, in their order."""
    for key in _KEYS:
        np.lib.format.write_array(f, np.asarray(arrays[key]), allow_pickle=False)


def build_sidecar(data: bytes) -> dict[str, np.ndarray] | None:
    """The companion arrays of the JSON bytes ``data``; None when the fast reader does not apply to them or
    an entry fails the checks (then scoring reads the JSON and names what is wrong)."""
    cut = read_cut(data, "")  # the checks of the JSON-only path: a companion only where it would apply
    if cut is None:
        return None
    _, doc, texts = cut
    results = doc["results"]  # its lists' entries hold the references 0 .. N-1 in order (read_cut checked)
    counts = [len(v) for v in results.values()]
    flat = [e for v in results.values() for e in v]
    sample_pos = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
    try:
        check_meta(doc, "")
        if max(counts, default=0) > MAX_BOXES_PER_SAMPLE:
            return None
        _, probs, xy, cls, score, ids = entry_arrays(flat, texts.k, texts.horizon, read_modes=False)
        track_codes(ids, sample_pos)
    except (SubmissionError, ValueError, TypeError, KeyError, AttributeError):
        return None
    n = len(flat)
    modes = np.empty((n, texts.k, texts.horizon, 2))
    try:
        for a in range(0, n, _CHUNK):  # bounded memory: a list of Python floats takes 4x its array
            modes[a:a + _CHUNK] = texts.parse(list(range(a, min(a + _CHUNK, n))))
    except SubmissionError:
        return None
    head = {"meta": doc["meta"], "samples": [[t, c] for t, c in zip(results, counts)], "ids": ids}
    return {"format": np.int64(FORMAT), "json_size": np.int64(len(data)),
            "json_sha256": np.frombuffer(hashlib.sha256(data).digest(), np.uint8),
            "head": np.frombuffer(json.dumps(head).encode(), np.uint8), "cls": cls, "score": score, "xy": xy,
            "probs": probs, "modes": modes}


def write_prediction_file(path: str | Path, doc: dict[str, Any], *, sidecar: bool = True) -> Path:
    """Write the prediction file ``doc`` as strict JSON at ``path`` and (``sidecar``) its companion beside it,
    each atomically (temp file, fsync, rename). A companion that cannot be built (orjson missing, a doc
    the fast reader refuses) is not written, and an old one at its path is removed."""
    path = Path(path)
    data = json.dumps(doc, allow_nan=False).encode()
    write_atomic(path, lambda f: f.write(data))
    _write_sidecar(path, data if sidecar else None)
    return path


def write_sidecar(path: str | Path) -> Path | None:
    """Write (or replace) the companion of the existing prediction file at ``path``; its path, or None
    (and no companion left) when the file does not allow one. For files from elsewhere that are scored
    often: the companion is then trusted as this call's output."""
    path = Path(path)
    return _write_sidecar(path, path.read_bytes())


def _write_sidecar(path: Path, data: bytes | None) -> Path | None:
    side = sidecar_path(path)
    arrays = build_sidecar(data) if data is not None else None
    if arrays is None:
        side.unlink(missing_ok=True)
        return None
    write_atomic(side, lambda f: write_records(f, arrays))
    return side


def _note(side: Path, why: str) -> None:
    print(f"motp-score: ignoring {side} ({why}); reading the JSON instead", file=sys.stderr)


@dataclass
class Companion:
    """A prediction file as its companion gives it: :func:`check_meta`'s document (meta only), the file's
    sample tokens and entry counts [S], and the N entries' columns in file order."""

    doc: dict[str, Any]
    tokens: list[str]
    counts: np.ndarray  # [S] int64
    ids: list  # [N] tracking_id (str or int)
    cls: np.ndarray  # [N] int64
    score: np.ndarray  # [N]
    xy: np.ndarray  # [N, 2]
    probs: np.ndarray  # [N, K]
    modes: ModeArray  # [N, K, T, 2]


def read_sidecar(path: str | Path, digest: JsonDigest | None = None) -> Companion | None:
    """The prediction file at ``path`` from its companion; None when there is none, or (one line on stderr)
    when it is stale, unreadable, inconsistent or of another format. ``digest``: the :class:`JsonDigest` of
    ``path`` if already started. Raises :class:`SubmissionError` naming the entry whose numbers in a valid
    companion are NaN or infinite."""
    path = Path(path)
    side = sidecar_path(path)
    if _orjson is None or not side.is_file() or not path.is_file():
        return None
    digest = digest if digest is not None else JsonDigest(path)
    try:
        a = read_records(side)
    except (OSError, ValueError, EOFError) as e:
        return _note(side, f"unreadable: {type(e).__name__}: {e}")
    fmt, size, sha = a["format"], a["json_size"], a["json_sha256"]
    if fmt.shape != () or fmt.dtype.kind != "i" or int(fmt) != FORMAT:
        return _note(side, f"format {fmt.tolist()!r}, expected {FORMAT}")
    if size.shape != () or size.dtype.kind != "i" or int(size) != path.stat().st_size:
        return _note(side, "written for another version of the JSON: size differs")
    try:
        json_sha = digest.value()
    except OSError as e:
        return _note(side, f"the JSON could not be hashed: {e}")
    if sha.dtype != np.uint8 or sha.shape != (32,) or sha.tobytes() != json_sha:
        return _note(side, "written for another version of the JSON: SHA-256 differs")
    c = _companion(a)
    if c is None:
        return _note(side, "arrays of the wrong type or shape, or not of one file")
    bad_entry = _non_finite(c)
    if bad_entry is not None:
        row, field = bad_entry
        sample = int(np.searchsorted(np.cumsum(c.counts), row, side="right"))
        entry = row - int(np.sum(c.counts[:sample]))
        raise SubmissionError(f"{path}: sample {c.tokens[sample]!r} entry {entry}: {field} has NaN or infinite values "
                              f"(in its companion {side.name})")
    return c


def _companion(a: dict[str, np.ndarray]) -> Companion | None:
    """The :class:`Companion` of the records ``a``, or None where their types and shapes do not fit together."""
    head, cls, score, xy, probs, modes = (a[k] for k in ("head", "cls", "score", "xy", "probs", "modes"))
    if head.dtype != np.uint8 or head.ndim != 1 or cls.dtype != np.int64 or any(
            x.dtype != np.float64 for x in (score, xy, probs, modes)):
        return None
    try:
        doc = _orjson.loads(head.data)
        meta, samples, ids = doc["meta"], doc["samples"], doc["ids"]
        tokens = [t for t, _ in samples]
        counts = np.array([n for _, n in samples], dtype=np.int64).reshape(-1)
    except (_orjson.JSONDecodeError, TypeError, KeyError, ValueError):
        return None
    n = len(ids) if isinstance(ids, list) else -1
    if not (isinstance(meta, dict) and all(isinstance(t, str) for t in tokens) and len(set(tokens)) == len(tokens)
            and (counts >= 0).all() and counts.sum() == n and set(map(type, ids)) <= {str, int}
            and cls.shape == score.shape == (n,) and xy.shape == (n, 2) and probs.ndim == 2 and modes.ndim == 4
            and len(probs) == len(modes) == n and modes.shape[1] == probs.shape[1] and modes.shape[3] == 2
            and (meta.get("k"), meta.get("horizon")) == modes.shape[1:3]
            and ((cls >= 0) & (cls < len(TRACKING_CLASSES))).all()):
        return None
    return Companion({"meta": meta, "results": {}}, tokens, counts, ids, cls, score, xy, probs, ModeArray(modes))


def _non_finite(c: Companion) -> tuple[int, str] | None:
    """(file-order row, field) of the first entry with a NaN or infinite number, or None."""
    for field, arr in (("modes", c.modes.modes), ("probs", c.probs), ("translation", c.xy), ("tracking_score", c.score)):
        bad = ~np.isfinite(arr).reshape(len(arr), -1).all(axis=1) if arr.size else np.zeros(0, bool)
        if bad.any():
            return int(np.argmax(bad)), field
    return None

