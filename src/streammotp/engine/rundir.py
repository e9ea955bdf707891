"""One training run per run folder: a fresh run claims its folder, so two runs never share checkpoints.

Two trainings started in the same second (two shells, a job array) used to get the same Hydra run
folder and overwrote each other's ``last.pt``; a resume would then continue the wrong run. The claim
is an exclusively created marker file; resuming reuses the folder of the run it continues.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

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
        raise RunDirTaken(f"run folder {run_dir} already holds another training run ({owner}); start this one "
                          f"elsewhere (hydra.run.dir=...) or continue that one (resume=...)") from None
    with os.fdopen(fd, "w") as f:
        f.write(f"pid {os.getpid()} on {socket.gethostname()} at {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
    return run_dir
