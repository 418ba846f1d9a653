"""Figures: ours vs the paper per table, and expert usage per task and per navigation step (samenav.report.routing).

matplotlib runs on the Agg backend (no display needed in CI or on a cluster node).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from samenav.metrics.names import metric_name

# the routing figure is the run report's (a run draws it at its end); the tables draw the same for a row's seeds
from samenav.report.routing import (  # noqa: F401
    ROUTING_STATS_FILES,
    RoutingStats,
    find_routing_stats,
    load_routing_stats,
    merge_routing_stats,
    parse_routing_stats,
    routing_figure,
)
from samenav.tables.collect import TableResult


def table_figure(table: TableResult, path: Path) -> Path | None:
    """Bars of our mean ± std beside the paper's marker, one panel per (column group, metric) in ``figure_metrics``.

    Rows without a run of ours and without a paper number are left out of a panel; returns None when the table
    has nothing to plot (no ``figure_metrics``).
    """
    spec = table.spec
    cols = [(i, c) for i, c in enumerate(spec.columns) if c.metric in spec.figure_metrics]
    rows = [rr for rr in table.rows if not rr.row.paper_only]
    if not cols or not rows:
        return None
    ncols = min(4, len(cols))
    nrows = -(-len(cols) // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(3.4 * ncols, 3.6 * nrows + 0.6), squeeze=False, layout="constrained"
    )
    labels = [_short(rr.row.label) for rr in rows]
    x = np.arange(len(rows))
    for ax, (i, col) in zip(axes.flat, cols):
        cells = [rr.cells[i] for rr in rows]
        ours = np.array([np.nan if c.mean is None else c.mean for c in cells])
        err = np.array([0.0 if c.std is None else c.std for c in cells])
        paper = np.array([np.nan if c.paper is None else float(c.paper) for c in cells])
        ax.bar(x, np.nan_to_num(ours), yerr=err, color="tab:blue", alpha=0.8, label="ours", capsize=2)
        for xi, o in zip(x, ours):
            if np.isnan(o):
                ax.text(xi, 0, "–", ha="center", va="bottom", fontsize=8)
        ax.plot(x, paper, "o", mfc="none", mec="tab:red", label="paper")
        ax.set_title(f"{col.group}\n{metric_name(col.metric)}", fontsize=8)
        ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
        ax.tick_params(axis="y", labelsize=7)
    for ax in list(axes.flat)[len(cols) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{spec.title} — profile {table.profile}, seeds {', '.join(map(str, table.seeds))}", fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _short(label: str, width: int = 24) -> str:
    """Tick label: the row label, cut to ``width`` characters so long labels do not squash the panels."""
    label = label.strip()
    return label if len(label) <= width else label[: width - 1] + "…"
