"""Checkpoints: one file, written atomically, loadable with ``torch.load(weights_only=True)``.

Contents (docs/design.md, "File formats"): ``format_version``, ``model``, ``optimizer``, ``scheduler`` (state
dicts), ``scaler`` (AMP, may be None), ``epoch`` (completed epochs), ``step`` (optimizer steps),
``rng`` (torch/numpy/python states as tensors), ``sampler`` (per-rank window-sampler state, a list
indexed by rank), ``world_size``, ``config`` (resolved config, plain dict), ``mlflow_run_id``,
``data_hash``, ``detection_hash``, ``metrics`` (last val metrics), ``best`` ({metric, value, mode}).

A run folder keeps ``last.pt`` (every epoch), ``last.prev.pt`` (the one before) and ``best.pt``.
``load_latest`` detects a torn or truncated ``last.pt`` (clear error, logged) and falls back to
``last.prev.pt``. ``resolve_checkpoint`` turns ``resume=`` / ``ckpt=`` (a file, a run folder or an
MLflow run id) into a file path; ``plan_resume`` says whether a resume continues in that file's folder.
"""

from __future__ import annotations

import hashlib
import logging
import os
import random
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from streammotp.atomic import fsync_dir, write_atomic
from streammotp.cli_errors import InputError

FORMAT_VERSION = 1
LAST = "last.pt"
PREVIOUS = "last.prev.pt"
BEST = "best.pt"
REQUIRED_KEYS = ("format_version", "model", "epoch", "step", "config")
_DIGEST_KEY = "sha256"

log = logging.getLogger(__name__)


class CheckpointError(InputError, RuntimeError):
    """A checkpoint file is missing, torn, truncated or not a streammotp checkpoint."""


def _payload_digest(blob: bytes) -> str:
    return hashlib.sha256(blob).hexdigest()


def save_atomic(state: Mapping[str, Any], path: str | Path) -> Path:
    """Write ``state`` to ``path`` via a temp file in the same folder, fsync, rename.

    On disk: ``{"sha256": hex digest, "payload": uint8 tensor of torch.save(state)}``, so truncation
    *and* silent corruption inside the zip are detected on load, not just a broken zip directory.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    import io

    buf = io.BytesIO()
    torch.save(dict(state), buf)
    blob = buf.getvalue()
    wrapped = {_DIGEST_KEY: _payload_digest(blob), "payload": torch.frombuffer(bytearray(blob), dtype=torch.uint8)}
    write_atomic(path, lambda fh: torch.save(wrapped, fh), mode=0o600)
    fsync_dir(path.parent)
    return path


def load(path: str | Path) -> dict[str, Any]:
    """Load and verify a checkpoint (weights_only, onto CPU); ``CheckpointError`` names the file."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        wrapped = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - every failure of the zip/pickle layer means a broken file
        raise CheckpointError(f"checkpoint {path} is torn or truncated ({type(err).__name__}: {err})") from err
    if not isinstance(wrapped, dict) or _DIGEST_KEY not in wrapped or "payload" not in wrapped:
        raise CheckpointError(f"{path} is not a streammotp checkpoint (no '{_DIGEST_KEY}'/'payload' entries)")
    blob = wrapped["payload"].numpy().tobytes()
    if _payload_digest(blob) != wrapped[_DIGEST_KEY]:
        raise CheckpointError(f"checkpoint {path} is corrupt: sha256 of its payload does not match")
    import io

    state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks fields {missing}")
    if state["format_version"] > FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} has format_version {state['format_version']}; this "
                              f"streammotp reads <= {FORMAT_VERSION}")
    return state


def save_last(state: Mapping[str, Any], folder: str | Path) -> Path:
    """Write ``folder/last.pt``, keeping the previous one as ``last.prev.pt``.

    The new file is complete on disk before the old one moves, so at every instant at least one
    good checkpoint exists under one of the two names.
    """
    folder = Path(folder)
    tmp = save_atomic(state, folder / ".last.new.pt")
    last = folder / LAST
    if last.exists():
        os.replace(last, folder / PREVIOUS)
    os.replace(tmp, last)
    fsync_dir(folder)
    return last


def load_latest(folder: str | Path) -> tuple[dict[str, Any], Path]:
    """The newest good checkpoint of a run folder: ``last.pt``, else ``last.prev.pt`` (logged)."""
    folder = Path(folder)
    errors = []
    for name in (LAST, PREVIOUS):
        path = folder / name
        if not path.exists():
            continue
        try:
            return load(path), path
        except CheckpointError as err:
            log.error("%s; trying the previous checkpoint", err)
            errors.append(str(err))
    raise CheckpointError(f"no usable checkpoint in {folder}" + (": " + "; ".join(errors) if errors else ""))


def plan_resume(ref: str | Path, root: str | Path, *, client=None) -> tuple[dict[str, Any], Path, bool]:
    """The checkpoint ``resume=ref`` names, loaded: (state, the file read, whether to continue in its folder).

    A run folder or run id resumes from its newest good checkpoint (:func:`load_latest`); a file, from that
    file. The run continues in the file's folder only when that folder is under ``root`` and the file is
    its newest checkpoint (no fewer steps than :func:`load_latest` finds there): otherwise continuing there
    would overwrite later epochs and log MLflow steps twice, so the caller starts a new run folder (and a
    new MLflow run) from it.
    """
    path = resolve_checkpoint(ref, client=client, root=root)
    folder = path.parent
    latest = None
    if (folder / LAST).exists() or (folder / PREVIOUS).exists():
        try:
            latest = load_latest(folder)
        except CheckpointError:
            latest = None
    state, used = latest if path.name == LAST and latest is not None else (load(path), path)
    newest = latest is not None and int(state["step"]) >= int(latest[0]["step"])
    under_root = folder.resolve().is_relative_to(Path(root).expanduser().resolve())
    return state, used, newest and under_root


def rng_state() -> dict[str, Any]:
    """torch, numpy and python RNG states as tensors/plain types (weights_only-safe)."""
    np_state = np.random.get_state()
    py_version, py_internal, py_gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {"keys": torch.from_numpy(np_state[1].astype(np.int64)), "pos": int(np_state[2]),
                  "has_gauss": int(np_state[3]), "cached": float(np_state[4])},
        "python": {"version": py_version, "internal": torch.tensor(py_internal, dtype=torch.int64),
                   "gauss": py_gauss},
        "cuda": [s for s in torch.cuda.get_rng_state_all()] if torch.cuda.is_available() else [],
    }


def set_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["cached"]))
    p = state["python"]
    random.setstate((p["version"], tuple(int(x) for x in p["internal"].tolist()), p["gauss"]))
    if state.get("cuda") and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def check_reference(ref: str | Path, key: str, store=None) -> None:
    """Refuse a ``resume=`` / ``ckpt=`` value that names nothing, before anything is built: no such file or
    folder, and no MLflow store (``store``: a ``TrackingStore``, None with ``logger=none``) to look it up in
    as a run id. A run id of a store that exists is looked up where it is used."""
    text = str(ref)
    if Path(text).expanduser().exists():
        return
    if "/" in text or text.endswith(".pt"):
        raise CheckpointError(f"{key}={text}: no such checkpoint file or run folder")
    if store is None:
        raise CheckpointError(f"{key}={text}: no checkpoint file or run folder of that name, and with logger=none "
                              f"no MLflow store to look it up as a run id")
    if store.db_path is not None and not store.db_path.exists():
        raise CheckpointError(f"{key}={text}: no checkpoint file or run folder of that name, and no MLflow store "
                              f"({store.db_path}) to look it up as a run id: run from the project folder (or set "
                              f"STREAMMOTP_HOME), or give the checkpoint's path")


def resolve_checkpoint(ref: str | Path, *, which: str = "last", client=None, download_dir: str | Path | None = None,
                       root: str | Path | None = None) -> Path:
    """``resume=`` / ``ckpt=`` -> a checkpoint file.

    ``ref`` may be a checkpoint file, a run folder (``which``: ``last`` or ``best``; a torn ``last.pt``
    is handled later by ``load_latest``), or an MLflow run id: its ``streammotp.checkpoint`` tag names
    the local folder (relative to ``root``, ``paths.root``: a copied project finds its own copy); when
    that folder is gone the file is downloaded from the run's artifacts (``checkpoints/<which>.pt``).
    """
    if which not in ("last", "best"):
        raise ValueError(f"which must be 'last' or 'best', got {which!r}")
    name = LAST if which == "last" else BEST
    path = Path(str(ref)).expanduser()
    if path.is_file():
        return path.resolve()
    if path.is_dir():
        for candidate in ((name, PREVIOUS) if which == "last" else (name,)):
            if (path / candidate).exists():
                return (path / candidate).resolve()
        raise CheckpointError(f"run folder {path} holds no {name}")
    text = str(ref)
    if "/" in text or text.endswith(".pt"):
        raise CheckpointError(f"checkpoint {ref} does not exist")
    if client is None:
        raise CheckpointError(f"{ref!r} is neither a checkpoint path nor a folder, and no MLflow client was given "
                              f"to look it up as a run id")
    from streammotp.engine.mlflow_store import TAG_CHECKPOINT
    from streammotp.engine.rootpath import from_root

    try:
        run = client.get_run(text)
    except Exception as err:  # noqa: BLE001
        raise CheckpointError(f"{ref!r} is not a checkpoint path and not an MLflow run id of this store ({err})") from err
    recorded = run.data.tags.get(TAG_CHECKPOINT)
    folder = from_root(recorded, root) if recorded else None
    if folder is not None and folder.is_dir():
        return resolve_checkpoint(folder, which=which)
    target = Path(download_dir or tempfile.mkdtemp(prefix=f"ckpt-{text[:8]}-"))
    try:
        local = client.download_artifacts(text, f"checkpoints/{name}", str(target))
    except Exception as err:  # noqa: BLE001
        raise CheckpointError(f"run {text} has no local checkpoint folder ({folder}) and no artifact "
                              f"checkpoints/{name} ({err})") from err
    return Path(local).resolve()
