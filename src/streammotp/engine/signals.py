"""SIGTERM/SIGINT (SLURM preemption, Ctrl-C): remember the request, let the trainer stop cleanly.

The handler only sets a flag; the trainer finishes the current optimizer step, writes a checkpoint
and ends the MLflow run as KILLED with tag ``streammotp.resumable=true``. A second Ctrl-C restores
Python's default behaviour (KeyboardInterrupt) for a user who really wants out now.
"""

from __future__ import annotations

import signal
import threading


class StopRequest:
    """Installed around ``fit``; ``requested`` holds the signal name once one arrived."""

    def __init__(self, signals=(signal.SIGTERM, signal.SIGINT)):
        self.requested: str | None = None
        self._signals = signals
        self._previous: dict = {}

    def _handle(self, signum, frame):
        name = signal.Signals(signum).name
        if self.requested is not None and signum == signal.SIGINT:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        self.requested = name

    def __enter__(self) -> "StopRequest":
        if threading.current_thread() is threading.main_thread():
            for sig in self._signals:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
