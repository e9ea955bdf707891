"""JSON reading for large nuScenes tables: orjson when installed (several times faster), else json."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

try:
    import orjson as _orjson
except ImportError:  # optional
    _orjson = None


def read_json(path: str | Path) -> Any:
    data = Path(path).read_bytes()
    if _orjson is not None:
        try:
            return _orjson.loads(data)
        except _orjson.JSONDecodeError:
            pass  # e.g. NaN literals, which orjson refuses and json accepts: let json decide
    return json.loads(data)
