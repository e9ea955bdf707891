"""Reading a JSON file of the nuScenes format with an error that names the file (stdlib, orjson when installed).

Every reader of a user's JSON file parses through :func:`parse_json`, so a document nested deeper than
the parser can follow is refused as invalid JSON (``json.JSONDecodeError``) instead of ending in a
``RecursionError``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

try:  # the one optional import of it, shared by the readers built on it (None when absent)
    import orjson
except ImportError:  # optional: without it json parses (slower, same values)
    orjson = None


def parse_json(data: bytes | str) -> Any:
    """The parsed document: orjson when installed (several times faster), else (and for what orjson refuses,
    e.g. NaN literals or nesting beyond its limit) json; too deep for json too: ``json.JSONDecodeError``."""
    if orjson is not None:
        try:
            return orjson.loads(data)
        except orjson.JSONDecodeError:
            pass  # let json decide
    try:
        return json.loads(data)
    except RecursionError:
        raise json.JSONDecodeError("nested deeper than the parser's recursion limit", "", 0) from None


def load_json(path: str | Path, error: type[Exception], missing: str) -> Any:
    """Parse ``path``; a missing file raises ``error("<path>: <missing>")``, bad JSON ``error`` naming the path."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: {missing}") from None
    try:
        return parse_json(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise error(f"{path}: not valid JSON ({e})") from None
