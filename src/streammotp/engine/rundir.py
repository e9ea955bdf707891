"""One training run per run folder: a fresh run claims its folder, so two runs never share checkpoints.

Two trainings started in the same second (two shells, a job array) used to get the same Hydra run
folder and overwrote each other's ``last.pt``; a resume would then continue the wrong run. The claim
is an exclusively created marker file; resuming reuses the folder of the run it continues. A folder
whose claimant is gone (its process has ended on this host, or it ran on another host) and which
holds no checkpoint is claimed again: a requeued job that died before its first checkpoint restarts
in its own folder, and nothing is lost.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

from streammotp.engine.checkpoint import BEST, LAST, PREVIOUS

MARKER = ".streammotp-run"


class RunDirTaken(RuntimeError):
    """The run folder already belongs to another training run."""


def claim_run_dir(run_dir: str | Path) -> Path:
    """Create ``run_dir`` and claim it for this process; :class:`RunDirTaken` names the owner if taken."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    marker = run_dir / MARKER
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        owner = marker.read_text(errors="replace").strip() or "unknown"
        if any((run_dir / name).exists() for name in (LAST, PREVIOUS, BEST)) or _alive(owner):
            raise RunDirTaken(f"run folder {run_dir} already holds another training run ({owner}); start this "
                              f"one elsewhere (hydra.run.dir=...) or continue that one (resume=...)") from None
        fd = os.open(marker, os.O_TRUNC | os.O_WRONLY)
    with os.fdopen(fd, "w") as f:
        f.write(f"pid {os.getpid()} on {socket.gethostname()} at {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
    return run_dir


def _alive(owner: str) -> bool:
    """Whether the claimant named by a marker (``pid N on HOST at ...``) still runs; unreadable: assume so."""
    parts = owner.split()
    if len(parts) < 4 or parts[0] != "pid" or parts[2] != "on" or not parts[1].isdigit():
        return True
    if parts[3] != socket.gethostname():
        return False  # another host: a requeued job's earlier attempt; only a checkpoint protects the folder
    try:
        os.kill(int(parts[1]), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
