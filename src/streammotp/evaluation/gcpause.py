"""Cyclic garbage collection paused while scoring builds its many small objects.

Parsing a prediction file or the tables makes millions of dicts, lists and floats, none of them in
reference cycles; each of them counts towards the collector's thresholds, so it runs over and over on a
growing heap while the objects are made, for longer than the parse itself takes. Pausing it there
changes no result: the objects are freed by reference counting as before, and any cycle is collected
at the next collection after the pause.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator


@contextmanager
def paused_gc() -> Iterator[None]:
    """Disable the cyclic collector for the block; re-enable it after only if it was enabled before."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
