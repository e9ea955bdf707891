"""JSON reading for large nuScenes tables: orjson when installed (several times faster), else json."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

try:  # the one optional import of it, shared by the evaluation's readers (None when absent)
    import orjson
except ImportError:  # optional: without it the fast readers built on it step aside
    orjson = None


def read_json(path: str | Path) -> Any:
    data = Path(path).read_bytes()
    if orjson is not None:
        try:
            return orjson.loads(data)
        except orjson.JSONDecodeError:
            pass  # e.g. NaN literals, which orjson refuses and json accepts: let json decide
    return json.loads(data)
