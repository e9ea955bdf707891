"""JSON reading for large nuScenes tables: orjson when installed (several times faster), else json."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from streammotp.nusc.jsonfile import parse_json

__all__ = ["read_json"]


def read_json(path: str | Path) -> Any:
    return parse_json(Path(path).read_bytes())
