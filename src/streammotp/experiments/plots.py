"""The sweep plot of a table: each metric against one row key, a line per value of another, +- std."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from streammotp.experiments.spec import PlotSpec
from streammotp.experiments.tables import Table

TITLE_PT = 8


def _num(v: str):
    try:
        return float(v)
    except ValueError:
        return None


def sweep_plot(table: Table, plot: PlotSpec, path: str | Path) -> Path | None:
    """Write the plot as PNG; None when the table lacks the plot's keys or has no finished values."""
    fig = sweep_figure(table, plot)
    if fig is None:
        return None
    path = Path(path)
    fig.savefig(path)
    return path


def sweep_figure(table: Table, plot: PlotSpec):
    """The plot as a matplotlib Figure (None as :func:`sweep_plot`). Categories (a non-numeric ``x``) and
    lines keep the table's row order; the title is wrapped to the figure's width, never cut."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if plot.x not in table.group_by or (plot.hue and plot.hue not in table.group_by):
        return None
    ys = [y for y in plot.y if y in table.metrics]
    if not ys or not any(r.cells[y].n for r in table.rows for y in ys):
        return None
    xi = table.group_by.index(plot.x)
    hi = table.group_by.index(plot.hue) if plot.hue else None
    others = [i for i in range(len(table.group_by)) if i not in (xi, hi)]
    width_in = 4.2 * len(ys)
    fig = Figure(figsize=(width_in, 3.4), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    xs_all = [r.key[xi] for r in table.rows]
    numeric = all(_num(x) is not None for x in xs_all)
    cats = sorted(set(xs_all), key=_num) if numeric else list(dict.fromkeys(xs_all))  # the table's row order
    for j, y in enumerate(ys):
        ax = fig.add_subplot(1, len(ys), j + 1)
        series: dict[str, list] = {}
        for r in table.rows:
            label = ", ".join(filter(None, [f"{plot.hue}={r.key[hi]}" if hi is not None else "",
                                            *(f"{table.group_by[i]}={r.key[i]}" for i in others)])) or y
            c = r.cells[y]
            if c.n:
                x = _num(r.key[xi]) if numeric else cats.index(r.key[xi])
                series.setdefault(label, []).append((x, c.mean, 0.0 if math.isnan(c.std) else c.std))
        for label, pts in series.items():
            pts.sort()
            ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[p[2] for p in pts], marker="o", capsize=3,
                        label=label)
        if not numeric:
            ax.set_xticks(range(len(cats)), cats, rotation=20)
        elif len(cats) <= 12:
            ax.set_xticks([_num(c) for c in cats], cats)
        ax.set_xlabel(plot.x)
        ax.set_ylabel(y)
        ax.grid(alpha=0.3)
        if len(series) > 1 or hi is not None:
            ax.legend(fontsize=7)
    fig.suptitle(textwrap.fill(table.title, width=int(width_in * 72 / (0.6 * TITLE_PT))), fontsize=TITLE_PT)
    return fig
