"""What every command does with input it cannot use: one line on stderr naming what is wrong and what to
do, exit code 2, and the traceback only when asked for (``HYDRA_FULL_ERROR=1``, or ``--debug``).

An error is the user's to fix when its class derives from :class:`InputError` (``DataError``,
``CheckpointError``, ``TrackingUnreachable``, ...); anything else is a bug and keeps its traceback.
Imports nothing heavy: ``motp-score`` and ``motp-viz`` start fast.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Callable, Iterator

DEBUG_FLAG = "--debug"
DEBUG_ENV = "HYDRA_FULL_ERROR"  # Hydra's own switch: one switch for our errors and Hydra's
EXIT_INPUT = 2


class InputError(Exception):
    """Input the user can fix (a path, a config value, a run id); the message is the whole report."""


class ConfigError(InputError, ValueError):
    """A config value that cannot work (wrong type, unknown choice); the message names the key."""


def take_debug_flag(argv: list[str]) -> list[str]:
    """``argv`` without ``--debug``; given, it turns tracebacks on (for Hydra's own errors too)."""
    if DEBUG_FLAG in argv:
        os.environ[DEBUG_ENV] = "1"
    return [a for a in argv if a != DEBUG_FLAG]


class _DebugFlag(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None) -> None:
        os.environ[DEBUG_ENV] = "1"


def add_debug_flag(parser: argparse.ArgumentParser) -> None:
    """``--debug`` on an argparse command: tracebacks on, as :func:`take_debug_flag` does for Hydra's."""
    parser.add_argument(DEBUG_FLAG, nargs=0, action=_DebugFlag, help="on an error, show its traceback")


def wants_traceback() -> bool:
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def report(prog: str, err: BaseException) -> int:
    """Say ``err`` as ``prog: error: message`` on stderr and return the exit code 2; with tracebacks on,
    re-raise it instead (call it from the ``except`` block)."""
    if wants_traceback():
        raise err
    message = " ".join(str(err).split("\n")).strip() or type(err).__name__
    print(f"{prog}: error: {message}", file=sys.stderr, flush=True)
    return EXIT_INPUT


@contextlib.contextmanager
def reported(prog: str, *also: type[BaseException], on_error: Callable[[], None] | None = None) -> Iterator[None]:
    """An :class:`InputError` (or one of ``also``) raised inside becomes :func:`report`'s line and
    ``SystemExit(2)``; ``on_error`` runs first (to remove what a failed start left)."""
    try:
        yield
    except (InputError, *also) as err:
        if on_error is not None:
            on_error()
        raise SystemExit(report(prog, err)) from None
