"""Progress of a long loop: a tqdm bar on a terminal, plain lines every N steps elsewhere.

Off a terminal (a log file, a pipe, a sweep's captured output) a bar's carriage-return refreshes
become one line each, so there it writes one ``desc n/total key=value ... rate`` line every
``every`` steps (and at the last) through ``emit`` instead.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import IO, Any


def is_terminal(stream: IO | None = None) -> bool:
    """Whether ``stream`` (default: stderr, where tqdm draws) is an interactive terminal."""
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


def to_stderr(line: str) -> None:
    """``emit`` for a command that prints rather than logs (where the bar would have been)."""
    print(line, file=sys.stderr, flush=True)


class Progress:
    """``update(n, **postfix)`` / ``close()`` as tqdm's; ``enabled=False`` shows nothing, ``every <= 0``
    shows nothing off a terminal."""

    def __init__(self, total: int, desc: str, every: int, emit: Callable[[str], Any], *, enabled: bool = True,
                 initial: int = 0, unit: str = "step", position: int = 0, leave: bool = True):
        self.total, self.desc, self.every, self.emit, self.unit = total, desc, every, emit, unit
        self.n = initial
        self._start_n, self._t0 = initial, time.monotonic()
        self.bar = None
        self.lines = enabled and every > 0
        if enabled and is_terminal():
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, initial=initial, desc=desc, unit=unit, position=position, leave=leave,
                            dynamic_ncols=True)
            self.lines = False

    def update(self, n: int = 1, **postfix: Any) -> None:
        self.n += n
        if self.bar is not None:
            if postfix:
                self.bar.set_postfix(postfix, refresh=False)
            self.bar.update(n)
        elif self.lines and (self.n % self.every == 0 or self.n == self.total):
            done = self.n - self._start_n
            rate = done / max(time.monotonic() - self._t0, 1e-9)
            shown = "".join(f" {k}={v}" for k, v in postfix.items())
            self.emit(f"{self.desc} {self.n}/{self.total}{shown} ({rate:.3g} {self.unit}/s)")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
