"""One training run per run folder: a run (fresh or resumed) claims its folder, so two runs never share checkpoints.

Two trainings started in the same second (two shells, a job array) used to get the same Hydra run
folder and overwrote each other's ``last.pt``; two resumes of one run both wrote it. The claim is a
marker file (``pid N on HOST at TIME``), decided and written under a lock file in the folder, whose
modification time the holder refreshes every ``HEARTBEAT_S`` while it runs. A claim is taken over only
when its holder is gone: its process has ended on this host, or (another host) its heartbeat is older
than ``STALE_S``, so a SIGKILLed or requeued job resumes and a live one is never joined. A fresh run
never claims a folder that holds checkpoints (only ``resume=`` continues it). The marker is removed when
its run ends (:func:`release_run_dir`).
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from pathlib import Path

from streammotp.atomic import write_text_atomic
from streammotp.cli_errors import InputError
from streammotp.engine.checkpoint import BEST, LAST, PREVIOUS

MARKER = ".streammotp-run"
LOCK = ".streammotp-run.lock"
HEARTBEAT_S = 30.0
"""How often a holder refreshes its claim (the marker's mtime)."""
STALE_S = 180.0
"""A claim from another host whose heartbeat is older than this is taken over (motp-runs' 'dead' too)."""

log = logging.getLogger(__name__)
_HELD: dict[Path, tuple[str, threading.Event]] = {}  # run folder -> (our marker text, heartbeat stop)


class RunDirTaken(InputError, RuntimeError):
    """The run folder already belongs to another training run."""


def claim_run_dir(run_dir: str | Path, *, resume: bool = False, heartbeat_s: float = HEARTBEAT_S) -> Path:
    """Create ``run_dir`` and claim it for this process; :class:`RunDirTaken` names the holder if taken.

    ``resume``: the folder's checkpoints are this run's to continue (a fresh run refuses them)."""
    import filelock

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    marker = run_dir / MARKER
    with filelock.FileLock(str(run_dir / LOCK)):
        holder = _holder(marker)
        if holder is not None and _alive(holder, marker):
            if resume:
                raise RunDirTaken(f"run folder {run_dir} is being written by another training run ({holder}); only "
                                  f"one process may continue it: wait for that one to end, or stop it")
            raise RunDirTaken(f"run folder {run_dir} already holds another training run ({holder}); start this one "
                              f"elsewhere (hydra.run.dir=...) or continue that one (resume=...)")
        checkpoints = [name for name in (LAST, PREVIOUS, BEST) if (run_dir / name).exists()]
        if checkpoints and not resume:
            raise RunDirTaken(f"run folder {run_dir} already holds another training run (its "
                              f"{', '.join(checkpoints)}); start this one elsewhere (hydra.run.dir=...) or continue "
                              f"that one (resume=...)")
        text = f"pid {os.getpid()} on {socket.gethostname()} at {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
        write_text_atomic(marker, text)
    stop = threading.Event()
    _HELD[run_dir] = (text, stop)
    threading.Thread(target=_beat, args=(marker, text, stop, heartbeat_s), name="run-claim-heartbeat",
                     daemon=True).start()
    return run_dir


def release_run_dir(run_dir: str | Path) -> None:
    """Stop refreshing the claim on ``run_dir`` and remove its marker if it is still this process's."""
    held = _HELD.pop(Path(run_dir), None)
    if held is None:
        return
    text, stop = held
    stop.set()
    marker = Path(run_dir) / MARKER
    if _holder(marker) == text.strip():
        marker.unlink(missing_ok=True)


def _beat(marker: Path, text: str, stop: threading.Event, period: float) -> None:
    while not stop.wait(period):
        if _holder(marker) != text.strip():
            log.error("the claim on %s is no longer this run's (%s)", marker.parent, _holder(marker))
            return
        try:
            os.utime(marker)
        except OSError:
            pass


def _holder(marker: Path) -> str | None:
    try:
        return marker.read_text(errors="replace").strip() or "unknown"
    except FileNotFoundError:
        return None


def _alive(holder: str, marker: Path) -> bool:
    """Whether the holder named by a marker (``pid N on HOST at ...``) still runs; unreadable: assume so."""
    parts = holder.split()
    if len(parts) < 4 or parts[0] != "pid" or parts[2] != "on" or not parts[1].isdigit():
        return True
    if parts[3] != socket.gethostname():
        try:
            return time.time() - marker.stat().st_mtime < STALE_S  # a requeued job's earlier attempt, or a live one
        except FileNotFoundError:
            return False
    try:
        os.kill(int(parts[1]), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
