"""The binary companion ("side-car") of a prediction file: its ``modes`` as one float64 array, so scoring
skips parsing ~90 % of the JSON's bytes.

``predictions.json`` stays the canonical file (DESIGN.md 'Formats'); ``predictions.json.sidecar`` beside
it is an optional accelerator written by :func:`write_prediction_file` (motp-eval's writer). It is five
``.npy`` records (``numpy.lib.format``, read with ``allow_pickle=False``) back to back, in this order
(not an ``.npz``: a zip member is read through a CRC check and a copy, a plain record straight into its
array):

- ``format`` int64 scalar (:data:`FORMAT`);
- ``json_size`` int64 scalar (a cheap first check) and ``json_sha256`` uint8 [32]: SHA-256 of the exact
  JSON bytes it describes (SHA-256 rather than BLAKE2b: ~1.2 GB/s here with SHA-NI against ~0.55 GB/s);
- ``skeleton`` uint8 [bytes]: the JSON text with each ``modes`` array replaced by the reference string
  :mod:`.prediction_json` uses, so every other field is validated by the same code as without companion;
- ``modes`` float64 [N, K, T, 2]: the arrays in reference (file) order, parsed from the JSON's own
  text by the reader of :mod:`.prediction_json`, so values are identical with and without companion.

A companion is used only when readable, of this format and its digest equals the JSON file's; else it
is ignored with one line on stderr and the JSON is read. The JSON is hashed in a background thread
(:class:`JsonDigest`: SHA-256 releases the GIL) while the records are read, or while the caller loads
the GT (:func:`~streammotp.evaluation.api.score` starts it first). The companion is trusted as the
writer's output: the digest proves it belongs to *this* JSON, not that its arrays are the JSON's numbers
(anyone can write a companion with the right digest). To score files of unknown origin, pass
``use_sidecar=False`` (``motp-score --no-sidecar``) or delete the companions. A companion is written
only where the JSON-only fast reader applies too (same nesting and number checks), so both paths accept
the same files. ``python -m streammotp.evaluation.prediction_sidecar P.json`` adds one to an existing file.
"""

from __future__ import annotations

import hashlib
import json
import mmap
import os
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.evaluation.jsonio import orjson as _orjson
from streammotp.evaluation.prediction_json import read_cut, ref_entry, ref_shape
from streammotp.evaluation.submission import SubmissionError

SUFFIX = ".sidecar"
FORMAT = 2  # 2: .npy records back to back (1 was an .npz)
_CHUNK = 2048
_KEYS = ("format", "json_size", "json_sha256", "skeleton", "modes")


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
    """The companion arrays of the JSON bytes ``data``; None when the fast reader does not apply to them
    (then scoring reads the JSON and names what is wrong)."""
    cut = read_cut(data, "")  # the checks of the JSON-only path: a companion only where it would apply
    if cut is None:
        return None
    skeleton, _, texts = cut
    n, k, horizon = len(texts.spans), texts.k, texts.horizon
    modes = np.empty((n, k, horizon, 2))
    try:
        for a in range(0, n, _CHUNK):  # bounded memory: a list of Python floats takes 4x its array
            modes[a:a + _CHUNK] = texts.parse(list(range(a, min(a + _CHUNK, n))))
    except SubmissionError:
        return None
    return {"format": np.int64(FORMAT), "json_sha256": np.frombuffer(hashlib.sha256(data).digest(), np.uint8),
            "json_size": np.int64(len(data)), "skeleton": np.frombuffer(skeleton, np.uint8), "modes": modes}


def _write_atomic(path: Path, write) -> None:
    """``write(f)`` into a temp file of its own beside ``path`` (concurrent writers do not share one), fsync,
    rename over ``path``: readers see the old file or the new one, never a part."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}-{os.urandom(4).hex()}.tmp")
    try:
        with open(tmp, "xb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_prediction_file(path: str | Path, doc: dict[str, Any], *, sidecar: bool = True) -> Path:
    """Write the prediction file ``doc`` as strict JSON at ``path`` and (``sidecar``) its companion beside it,
    each atomically (temp file, fsync, rename). A companion that cannot be built (orjson missing, a doc
    the fast reader refuses) is not written, and an old one at its path is removed."""
    path = Path(path)
    data = json.dumps(doc, allow_nan=False).encode()
    _write_atomic(path, lambda f: f.write(data))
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
    _write_atomic(side, lambda f: write_records(f, arrays))
    return side


def main(argv: list[str] | None = None) -> int:
    """``python -m streammotp.evaluation.prediction_sidecar P.json ...``: write each file's companion."""
    paths = sys.argv[1:] if argv is None else argv
    if not paths:
        print("usage: python -m streammotp.evaluation.prediction_sidecar PREDICTIONS.json ...", file=sys.stderr)
        return 2
    status = 0
    for p in paths:
        try:
            side = write_sidecar(p)
        except OSError as e:
            print(f"{p}: {e}", file=sys.stderr)
            status = 1
            continue
        if side is None:
            print(f"{p}: no companion (not a prediction file the fast reader takes; motp-score reads the JSON "
                  "and names what is wrong)", file=sys.stderr)
            status = 1
        else:
            print(side)
    return status


def _note(side: Path, why: str) -> None:
    print(f"motp-score: ignoring {side} ({why}); reading the JSON instead", file=sys.stderr)


def read_sidecar(path: str | Path, digest: JsonDigest | None = None) -> tuple[dict[str, Any], ModeArray] | None:
    """The cut document (every entry's ``modes`` a reference) and the :class:`ModeArray` of the prediction
    file at ``path``, from its companion; None when there is none, or (one line on stderr) when it is stale,
    unreadable or of another format. ``digest``: the :class:`JsonDigest` of ``path`` if already started.
    Raises :class:`SubmissionError` naming the entry whose modes in a valid companion are NaN or infinite."""
    path = Path(path)
    side = sidecar_path(path)
    if _orjson is None or not side.is_file() or not path.is_file():
        return None
    digest = digest if digest is not None else JsonDigest(path)
    try:
        arrays = read_records(side)
    except (OSError, ValueError, EOFError) as e:
        return _note(side, f"unreadable: {type(e).__name__}: {e}")
    fmt, size, sha = arrays["format"], arrays["json_size"], arrays["json_sha256"]
    if fmt.shape != () or fmt.dtype.kind != "i" or int(fmt) != FORMAT:
        return _note(side, f"format {fmt.tolist()!r}, expected {FORMAT}")
    if size.shape != () or size.dtype.kind != "i" or int(size) != path.stat().st_size:
        return _note(side, "written for another version of the JSON: size differs")
    skeleton, modes = arrays["skeleton"], arrays["modes"]
    if skeleton.dtype != np.uint8 or skeleton.ndim != 1 or modes.dtype != np.float64 or modes.ndim != 4 \
            or modes.shape[3] != 2:
        return _note(side, "arrays of the wrong type or rank")
    try:
        doc = _orjson.loads(skeleton.data)  # while the digest is still being computed
    except _orjson.JSONDecodeError as e:
        return _note(side, f"skeleton is not JSON: {e}")
    try:
        json_sha = digest.value()
    except OSError as e:
        return _note(side, f"the JSON could not be hashed: {e}")
    if sha.dtype != np.uint8 or sha.shape != (32,) or sha.tobytes() != json_sha:
        return _note(side, "written for another version of the JSON: SHA-256 differs")
    shape = ref_shape(doc, len(modes))
    if shape is None or shape != modes.shape[1:3]:
        return _note(side, f"modes {list(modes.shape)} do not fit the skeleton's entries and meta")
    bad = ~np.isfinite(modes).all(axis=(1, 2, 3))
    if bad.any():
        raise SubmissionError(f"{ref_entry(doc, int(np.argmax(bad)), str(path))}: modes has NaN or infinite values "
                              f"(in its companion {side.name})")
    return doc, ModeArray(modes)


if __name__ == "__main__":
    sys.exit(main())
