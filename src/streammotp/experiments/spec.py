"""Sweep files (``sweeps/<name>.yaml``): one paper table each, read into a typed ``SweepSpec``.

A file names the table's rows (the swept config keys), its metric columns, the grid, and two
scales: ``small`` (CPU, minutes) and ``paper`` (the paper's settings, a GPU). The grid is either a
Cartesian product (``grid: {key: [values]}``) or, when the table's rows are not a product (the
ablation's five rows), a list of ``experiment=`` choices (``cells: [conf/experiment names]``), or
both (the product of the two).

A scale may name a shared ``base`` (``sweeps/scales/<base>.yaml``: seeds, overrides, description);
its own ``overrides`` are then the delta on top of the base (a delta repeating a base override is
refused), and the base's overrides of keys the sweep itself sweeps are left out. ``minutes_per_cell``
states the measured wall time of one cell at this scale (null: not measured).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from streammotp.resources import sweeps_dir


_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")  # the name is a folder and file name of the sweep's outputs
_TOP_KEYS = {"name", "table", "description", "rows", "metrics", "grid", "cells", "overrides", "scales", "plot", "search"}
_SEARCH_KEYS = {"objective", "direction", "n_trials", "n_jobs", "sampler_seed", "params"}
_SCALE_KEYS = {"seeds", "overrides", "description", "base", "minutes_per_cell"}
_BASE_KEYS = {"seeds", "overrides", "description"}


@dataclass(frozen=True)
class Scale:
    """How big a sweep runs: seeds and the overrides every cell gets at this scale (resolved: the base's,
    then the sweep's ``delta``)."""

    name: str
    seeds: tuple[int, ...]
    overrides: tuple[str, ...]
    description: str = ""
    base: str | None = None
    delta: tuple[str, ...] = ()
    minutes_per_cell: float | None = None


@dataclass(frozen=True)
class PlotSpec:
    """A sweep plot: ``y`` metrics against the row key ``x``, one line per value of ``hue``."""

    x: str
    y: tuple[str, ...]
    hue: str | None = None


@dataclass(frozen=True)
class SearchSpec:
    """A hyper-parameter search with hydra-optuna-sweeper instead of a grid.

    ``params`` are Optuna sweep expressions (``interval(1e-4, 1e-3)``, ``choice(64, 128)``,
    ``range(1, 4)``, ``tag(log, interval(...))``). The study lives in memory (a sqlite study storage
    fails under SQLAlchemy 2): a killed search restarts its study from scratch when re-run; its
    finished trials stay in MLflow (same sweep run), and ``motp-runs --sweep NAME --best METRIC``
    ranks the trials of every attempt.
    """

    objective: str
    direction: str
    n_trials: int
    n_jobs: int
    sampler_seed: int
    params: dict[str, str]


@dataclass(frozen=True)
class SweepSpec:
    name: str
    table: str
    rows: tuple[str, ...]
    metrics: tuple[str, ...]
    grid: dict[str, tuple[str, ...]]
    cells: tuple[str, ...]
    overrides: tuple[str, ...]
    scales: dict[str, Scale]
    plot: PlotSpec | None = None
    description: str = ""
    search: SearchSpec | None = None
    path: Path | None = field(default=None, compare=False)

    def scale(self, name: str) -> Scale:
        try:
            return self.scales[name]
        except KeyError:
            raise ValueError(f"sweep {self.name!r} has no scale {name!r}; it has {sorted(self.scales)}") from None

    def sweep_overrides(self, seeds: tuple[int, ...]) -> list[str]:
        """Hydra multirun sweep dimensions: ``experiment=a,b``, ``key=v1,v2``, ``seed=0,1``.

        For a search: the Optuna sweeper, its settings and search space (seeds as a choice).
        """
        if self.search is not None:
            s = self.search
            out = ["hydra/sweeper=optuna", f"hydra.sweeper.direction={s.direction}", f"hydra.sweeper.n_trials={s.n_trials}",
                   f"hydra.sweeper.n_jobs={s.n_jobs}", "hydra.sweeper.storage=null",
                   f"hydra.sweeper.study_name={self.name}", f"hydra.sweeper.sampler.seed={s.sampler_seed}"]
            out += [f"{k}={v}" for k, v in s.params.items()]
            if len(seeds) > 1:
                out.append("seed=choice(" + ",".join(str(x) for x in seeds) + ")")
            else:
                out.append(f"seed={seeds[0]}")
            return out
        out = []
        if self.cells:
            out.append("experiment=" + ",".join(self.cells))
        for key, values in self.grid.items():
            out.append(f"{key}=" + ",".join(values))
        out.append("seed=" + ",".join(str(s) for s in seeds))
        return out

    def row_order(self) -> list[tuple[str, ...]]:
        """Rows in the grid's order when every row key is a grid key (else [], i.e. sorted)."""
        import itertools

        if not self.rows or any(r not in self.grid for r in self.rows):
            return []
        keys = list(self.grid)
        return [tuple(combo[keys.index(r)] for r in self.rows) for combo in itertools.product(*self.grid.values())]

    def n_cells(self, seeds: tuple[int, ...]) -> int:
        if self.search is not None:
            return self.search.n_trials
        n = max(len(self.cells), 1) * len(seeds)
        for values in self.grid.values():
            n *= len(values)
        return n

    def describe(self) -> dict[str, Any]:
        """The grid as recorded on the sweep's parent run (JSON-able)."""
        return {
            "name": self.name, "table": self.table, "rows": list(self.rows), "metrics": list(self.metrics),
            "grid": {k: list(v) for k, v in self.grid.items()}, "cells": list(self.cells),
            "overrides": list(self.overrides),
            "search": None if self.search is None else {**self.search.__dict__},
        }


def _str_list(value: Any, where: str) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ValueError(f"{where}: expected a list, got {type(value).__name__}")
    return tuple(_scalar(v, where) for v in value)


def _scalar(v: Any, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float, str)):
        return str(v)
    raise ValueError(f"{where}: expected a scalar, got {v!r}")


def parse(data: dict[str, Any], path: Path | None = None) -> SweepSpec:
    """Validate a sweep file's content; errors name the file and the field."""
    where = str(path) if path else "<sweep>"
    if not isinstance(data, dict):
        raise ValueError(f"{where}: a sweep file is a mapping")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}")
    for req in ("name", "rows", "metrics", "scales"):
        if req not in data:
            raise ValueError(f"{where}: missing field {req!r}")
    if not _PLAIN_NAME.fullmatch(str(data["name"])):
        raise ValueError(f"{where}: name {data['name']!r} must be a plain file name (letters, digits, '_', '-', '.')")
    grid_raw = data.get("grid") or {}
    if not isinstance(grid_raw, dict):
        raise ValueError(f"{where}: 'grid' must map config keys to lists of values")
    grid = {str(k): _str_list(v, f"{where}: grid.{k}") for k, v in grid_raw.items()}
    for k, v in grid.items():
        if not v:
            raise ValueError(f"{where}: grid.{k} is empty")
    cells = _str_list(data.get("cells"), f"{where}: cells")
    search = None
    if data.get("search"):
        sd = data["search"]
        bad = set(sd) - _SEARCH_KEYS
        if bad:
            raise ValueError(f"{where}: search: unknown field(s) {sorted(bad)}; allowed: {sorted(_SEARCH_KEYS)}")
        if sd.get("direction") not in ("minimize", "maximize"):
            raise ValueError(f"{where}: search.direction must be minimize or maximize, got {sd.get('direction')!r}")
        if not sd.get("objective") or not sd.get("params"):
            raise ValueError(f"{where}: search needs 'objective' (a metric key) and 'params' (the search space)")
        search = SearchSpec(str(sd["objective"]), str(sd["direction"]), int(sd.get("n_trials", 10)),
                            int(sd.get("n_jobs", 1)), int(sd.get("sampler_seed", 0)),
                            {str(k): str(v) for k, v in sd["params"].items()})
        if grid or cells:
            raise ValueError(f"{where}: a search has no 'grid' or 'cells' (its space is search.params)")
    elif not grid and not cells:
        raise ValueError(f"{where}: a sweep needs 'grid', 'cells' or 'search'")
    swept = {*grid, *(search.params if search else ()), "experiment", "seed"}
    scales = {}
    for sname, sdata in (data["scales"] or {}).items():
        if not isinstance(sdata, dict):
            raise ValueError(f"{where}: scales.{sname} must be a mapping")
        bad = set(sdata) - _SCALE_KEYS
        if bad:
            raise ValueError(f"{where}: scales.{sname}: unknown field(s) {sorted(bad)}")
        scales[str(sname)] = _scale(str(sname), sdata, swept, f"{where}: scales.{sname}")
    if "small" not in scales or "paper" not in scales:
        raise ValueError(f"{where}: scales must define 'small' (CPU) and 'paper' (GPU)")
    plot = None
    if data.get("plot"):
        p = data["plot"]
        y = p.get("y")
        plot = PlotSpec(str(p["x"]), _str_list(y if isinstance(y, list) else [y], f"{where}: plot.y"),
                        str(p["hue"]) if p.get("hue") else None)
    return SweepSpec(
        name=str(data["name"]), table=str(data.get("table", "")), rows=_str_list(data["rows"], f"{where}: rows"),
        metrics=_str_list(data["metrics"], f"{where}: metrics"), grid=grid, cells=cells,
        overrides=_str_list(data.get("overrides"), f"{where}: overrides"), scales=scales, plot=plot,
        description=str(data.get("description", "")), search=search, path=path,
    )


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    seeds = tuple(int(s) for s in _str_list(value, f"{where}.seeds"))
    if not seeds:
        raise ValueError(f"{where}.seeds is empty")
    return seeds


def load_base(name: str) -> dict[str, Any]:
    """A shared base scale (``sweeps/scales/<name>.yaml``), validated."""
    scales_dir = sweeps_dir() / "scales"
    path = scales_dir / f"{name}.yaml"
    if not _PLAIN_NAME.fullmatch(name) or not path.is_file():
        known = sorted(p.stem for p in scales_dir.glob("*.yaml"))
        raise ValueError(f"no base scale {name!r} ({path}); known: {known}")
    data = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    if not isinstance(data, dict) or set(data) - _BASE_KEYS:
        raise ValueError(f"{path}: a base scale is a mapping of {sorted(_BASE_KEYS)}")
    return {"seeds": _seeds(data.get("seeds", [0]), str(path)),
            "overrides": _str_list(data.get("overrides"), f"{path}: overrides"),
            "description": str(data.get("description", ""))}


def _scale(name: str, sdata: dict[str, Any], swept: set[str], where: str) -> Scale:
    """One scale, its base (if any) resolved: base overrides (without the swept keys), then the delta."""
    delta = _str_list(sdata.get("overrides"), f"{where}.overrides")
    minutes = sdata.get("minutes_per_cell")
    if minutes is not None and (isinstance(minutes, bool) or not isinstance(minutes, (int, float)) or minutes <= 0):
        raise ValueError(f"{where}.minutes_per_cell: expected a positive number of minutes or null, got {minutes!r}")
    minutes = None if minutes is None else float(minutes)
    own = str(sdata.get("description", ""))
    if sdata.get("base") is None:
        return Scale(name, _seeds(sdata.get("seeds", [0]), where), delta, own, minutes_per_cell=minutes)
    base_name = str(sdata["base"])
    base = load_base(base_name)
    copied = sorted(set(delta) & set(base["overrides"]))
    if copied:
        raise ValueError(f"{where}.overrides: {copied} repeat the base scale {base_name!r} "
                         f"({sweeps_dir() / 'scales' / base_name}.yaml); a delta holds only what differs")
    kept = [o for o in base["overrides"] if override_key(o) not in swept]
    seeds = _seeds(sdata["seeds"], where) if "seeds" in sdata else base["seeds"]
    description = "; ".join(d for d in (base["description"], own) if d)
    return Scale(name, seeds, tuple(merge_overrides(kept, delta)), description, base_name, delta, minutes)


def load(name_or_path: str) -> SweepSpec:
    """A sweep by name (``sweeps/<name>.yaml``) or by path to a YAML file."""
    folder = sweeps_dir()
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = folder / f"{name_or_path}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in folder.glob("*.yaml"))
        raise FileNotFoundError(f"no sweep file {path}; known sweeps: {known}")
    data = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    spec = parse(data, path)
    if path.parent == folder and spec.name != path.stem:
        raise ValueError(f"{path}: name {spec.name!r} differs from the file name {path.stem!r}")
    return spec


def override_key(override: str) -> str:
    """The key an override sets (``+a.b=1`` -> ``a.b``, ``hydra/launcher=x`` -> ``hydra/launcher``)."""
    key = override.split("=", 1)[0].strip()
    if key.startswith("override "):
        key = key[len("override "):]
    return key.lstrip("+~")


def merge_overrides(*lists) -> list[str]:
    """Concatenate override lists; for a key set more than once the last value wins (Hydra refuses
    the same key twice on one command line)."""
    out: dict[str, str] = {}
    for lst in lists:
        for o in lst:
            key = override_key(o)
            out.pop(key, None)
            out[key] = o
    return list(out.values())


def grid_json(spec: SweepSpec) -> str:
    return json.dumps(spec.describe(), sort_keys=True)
