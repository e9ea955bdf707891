"""Reading a JSON file of the nuScenes format with an error that names the file (stdlib only)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def load_json(path: str | Path, error: type[Exception], missing: str) -> Any:
    """Parse ``path``; a missing file raises ``error("<path>: <missing>")``, bad JSON ``error`` naming the path."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise error(f"{path}: {missing}") from None
    except json.JSONDecodeError as e:
        raise error(f"{path}: not valid JSON ({e})") from None
