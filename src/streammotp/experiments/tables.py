"""Paper-style tables from runs: rows = swept settings, columns = metric keys, mean +- std over seeds.

Only runs whose effective status is a result (``finished``) contribute values. Failed, killed,
dead and still-running runs are listed separately so that a missing seed is visible, never averaged.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field

from streammotp.experiments.history import RunRecord

PAPER_METRIC_FAMILIES = ("amota", "amotp", "mota", "minade", "minfde", "mr", "tc")
"""The columns of the paper's tables, in order (docs/design.md metric keys, resolved per family)."""

LOWER_IS_BETTER = re.compile(r"^(amotp|motp|faf|ids|frag|fp|fn|ml|minade|minfde|mr|mrfde|tc|loss)")


def lower_is_better(metric: str) -> bool:
    """Direction of a metric key (docs/design.md): errors, counts of mistakes and losses go down."""
    return bool(LOWER_IS_BETTER.match(metric))


def _horizon_of(key: str) -> float:
    m = re.search(r"_(\d+(?:\.\d+)?)s$", key)
    return float(m.group(1)) if m else math.inf


def default_metrics(runs: list[RunRecord], k: int = 6, horizon: float | None = None) -> list[str]:
    """Metric keys (docs/design.md) for the paper's columns, as present in ``runs``.

    Prediction families resolve to ``<family>_k{k}_{H}s`` (``tc_{H}s``) at ``horizon`` or, when
    None, at the shortest horizon any run logged. Families no run has are left out.
    """
    present = {m for r in runs for m in r.metrics}
    out = []
    for fam in PAPER_METRIC_FAMILIES:
        if fam in ("amota", "amotp", "mota"):
            if fam in present:
                out.append(fam)
            continue
        pattern = re.compile(rf"^{fam}_k{k}_\d+(?:\.\d+)?s$" if fam != "tc" else r"^tc_\d+(?:\.\d+)?s$")
        keys = sorted((m for m in present if pattern.match(m)), key=_horizon_of)
        if horizon is not None:
            keys = [m for m in keys if _horizon_of(m) == horizon]
        if keys:
            out.append(keys[0])
    return out


@dataclass
class Cell:
    """Aggregate of one metric over the result runs of one row."""

    values: list[float] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return sum(self.values) / len(self.values) if self.values else math.nan

    @property
    def std(self) -> float:
        """Sample standard deviation (ddof=1); NaN for fewer than two seeds."""
        if len(self.values) < 2:
            return math.nan
        m = self.mean
        return math.sqrt(sum((v - m) ** 2 for v in self.values) / (len(self.values) - 1))


@dataclass
class Row:
    key: tuple[str, ...]
    runs: list[RunRecord]
    cells: dict[str, Cell]
    not_results: list[RunRecord]

    @property
    def n_results(self) -> int:
        return sum(r.is_result for r in self.runs)


@dataclass
class Table:
    """Rows keyed by the values of ``group_by``; columns = ``metrics``; ``scope``: what the runs computed on
    (``dataset=... classes=...``, a line under the title)."""

    group_by: list[str]
    metrics: list[str]
    rows: list[Row]
    title: str = ""
    scope: str = ""

    @property
    def not_results(self) -> list[RunRecord]:
        return [r for row in self.rows for r in row.not_results]


def _sort_key(value: str | None) -> tuple:
    if value is None:
        return (2, "")
    try:
        return (0, float(value))
    except ValueError:
        return (1, value)


def group(
    runs: list[RunRecord],
    group_by: list[str],
    metrics: list[str],
    *,
    row_order: list[tuple[str, ...]] | None = None,
    title: str = "",
    scope: str = "",
) -> Table:
    """Group runs into rows by their values of ``group_by`` (params, then tags).

    ``row_order`` fixes the order of known rows (e.g. the sweep's grid); other rows follow sorted.
    """
    buckets: dict[tuple[str, ...], list[RunRecord]] = {}
    for run in runs:
        key = tuple("-" if run.value(g) is None else str(run.value(g)) for g in group_by)
        buckets.setdefault(key, []).append(run)
    order = list(row_order or [])
    keys = [k for k in order if k in buckets]
    keys += sorted((k for k in buckets if k not in order), key=lambda k: tuple(_sort_key(v) for v in k))
    rows = []
    for key in keys:
        members = buckets[key]
        cells = {m: Cell() for m in metrics}
        for run in members:
            if not run.is_result:
                continue
            for m in metrics:
                v = run.metrics.get(m)
                if v is not None and not math.isnan(v):
                    cells[m].values.append(float(v))
        rows.append(Row(key, members, cells, [r for r in members if not r.is_result]))
    return Table(list(group_by), list(metrics), rows, title, scope)


def _fmt(cell: Cell, digits: int) -> str:
    if cell.n == 0:
        return "-"
    if cell.n == 1:
        return f"{cell.mean:.{digits}f}"
    return f"{cell.mean:.{digits}f} +- {cell.std:.{digits}f}"


def _matrix(table: Table, digits: int) -> tuple[list[str], list[list[str]]]:
    header = [*table.group_by, "n", *table.metrics]
    body = []
    for row in table.rows:
        n = f"{row.n_results}"
        if row.not_results:
            n += f" (+{len(row.not_results)} not finished)"
        body.append([*row.key, n, *(_fmt(row.cells[m], digits) for m in table.metrics)])
    return header, body


def _not_results_lines(table: Table) -> list[str]:
    lines = []
    for run in table.not_results:
        lines.append(f"  {run.run_id}  {run.status:<8}  {run.name}")
    if lines:
        lines.insert(0, "runs that are not results (not averaged):")
    return lines


def render_text(table: Table, digits: int = 3) -> str:
    header, body = _matrix(table, digits)
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    line = lambda cells: "  ".join(c.rjust(w) if i >= len(table.group_by) else c.ljust(w)
                                   for i, (c, w) in enumerate(zip(cells, widths)))
    out = [table.title] if table.title else []
    out += [f"on {table.scope}"] if table.scope else []
    out += [line(header), "  ".join("-" * w for w in widths), *(line(r) for r in body)]
    out += _not_results_lines(table)
    return "\n".join(out) + "\n"


def render_markdown(table: Table, digits: int = 3) -> str:
    header, body = _matrix(table, digits)
    out = [f"**{table.title}**", ""] if table.title else []
    out += [f"on {table.scope}", ""] if table.scope else []
    out.append("| " + " | ".join(header) + " |")
    out.append("|" + "|".join("---" if i < len(table.group_by) else "---:" for i in range(len(header))) + "|")
    out += ["| " + " | ".join(r) + " |" for r in body]
    extra = _not_results_lines(table)
    if extra:
        out += ["", *extra]
    return "\n".join(out) + "\n"


def render_csv(table: Table) -> str:
    """Machine-readable: one column each for mean, std and count per metric; full precision."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    header = [*table.group_by, "n_finished", "n_not_finished"]
    for m in table.metrics:
        header += [f"{m}_mean", f"{m}_std", f"{m}_n"]
    writer.writerow(header)
    for row in table.rows:
        line = [*row.key, row.n_results, len(row.not_results)]
        for m in table.metrics:
            c = row.cells[m]
            line += ["" if c.n == 0 else repr(c.mean), "" if c.n < 2 else repr(c.std), c.n]
        writer.writerow(line)
    return buf.getvalue()


def render(table: Table, fmt: str, digits: int = 3) -> str:
    if fmt == "text":
        return render_text(table, digits)
    if fmt == "markdown":
        return render_markdown(table, digits)
    if fmt == "csv":
        return render_csv(table)
    raise ValueError(f"unknown table format {fmt!r}; expected text, markdown or csv")
