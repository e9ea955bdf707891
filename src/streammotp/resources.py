"""Where the config (``conf/``) and the sweep files (``sweeps/``) are.

Both stay top-level folders of the repository; a wheel ships them inside the package as
``streammotp/conf`` and ``streammotp/sweeps`` (pyproject.toml's ``package-dir``), so a non-editable
install finds them through :mod:`importlib.resources`. A checkout run from source (editable install or
``PYTHONPATH=src``) has no such copies and reads the repository's folders.
"""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path


def _folder(name: str, marker: str) -> Path:
    shipped = Path(str(resources.files("streammotp") / name))
    checkout = Path(__file__).resolve().parents[2] / name  # src/streammotp/ -> the repository
    for folder in (shipped, checkout):
        if (folder / marker).is_file():
            return folder
    raise FileNotFoundError(f"no {name}/ with {marker}: neither {shipped} (an installed wheel) nor {checkout} "
                            f"(a checkout); reinstall streammotp")


@functools.cache
def conf_dir() -> Path:
    """The Hydra config folder (``conf/``, root config ``config.yaml``)."""
    return _folder("conf", "config.yaml")


@functools.cache
def sweeps_dir() -> Path:
    """The sweep files' folder (``sweeps/<name>.yaml``, shared base scales in ``scales/``)."""
    return _folder("sweeps", "scales/small.yaml")
