"""The run's CSV log (Lightning's ``csv/metrics.csv``) read as series per metric, and the report's curve figures.

A log cut short by a crash or edited by hand still gives every row that parses: each damaged row or value is
recorded in ``CsvLog.problems`` (file, line, what is wrong) for the report to show, never dropped silently.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from samenav.data.episode import TASKS

CSV_FILE = Path("csv") / "metrics.csv"
LOSS_PARTS = ("teacher_nav", "sample_nav", "teacher_obj", "sample_obj")  # DAgger's parts of train/loss
VAL_METRICS = ("sr", "spl")


@dataclass
class CsvLog:
    """``series[key]`` is a list of (step, value) in file order; ``problems`` names what could not be read."""

    path: Path
    series: dict[str, list[tuple[int, float]]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def get(self, key: str) -> tuple[np.ndarray, np.ndarray] | None:
        points = self.series.get(key)
        if not points:
            return None
        steps, values = zip(*points)
        return np.asarray(steps), np.asarray(values, dtype=np.float64)

    def keys(self, prefix: str = "", suffix: str = "") -> list[str]:
        return [k for k in self.series if k.startswith(prefix) and k.endswith(suffix)]


def read_csv_log(path: Path) -> CsvLog:
    """Parse a Lightning CSV log; raises ``FileNotFoundError`` when there is none."""
    log = CsvLog(Path(path))
    with Path(path).open(newline="", errors="replace") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if not header:
            log.problems.append(f"{path}: empty file, no header")
            return log
        if "step" not in header:
            log.problems.append(f"{path}: no 'step' column in the header ({len(header)} columns)")
            return log
        step_col = header.index("step")
        for row in reader:
            line = reader.line_num
            if not row:
                continue
            if len(row) != len(header):
                log.problems.append(f"{path} line {line}: {len(row)} fields, the header has {len(header)}; row skipped")
                continue
            try:
                step = int(float(row[step_col]))
            except ValueError:
                log.problems.append(f"{path} line {line}: step {row[step_col]!r} is not a number; row skipped")
                continue
            for key, text in zip(header, row):
                if key in ("step", "epoch") or text == "":
                    continue
                try:
                    value = float(text)
                except ValueError:
                    log.problems.append(f"{path} line {line}: {key}={text!r} is not a number; value skipped")
                    continue
                if math.isfinite(value):
                    log.series.setdefault(key, []).append((step, value))
    return log


def _plot(ax: plt.Axes, log: CsvLog, key: str, label: str | None = None, **kw: object) -> bool:
    data = log.get(key)
    if data is None:
        return False
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # steps are whole numbers
    steps, values = data
    ax.plot(steps, values, marker="." if len(steps) < 30 else None, label=label or key, **kw)  # type: ignore[arg-type]
    return True


def training_figure(log: CsvLog, out: Path) -> tuple[Path | None, list[str]]:
    """Losses (total and per task), DAgger's loss parts, the MoE balance loss and the learning rate over steps.

    Returns the PNG (None when the log has no training series at all) and the series it looked for and did not find.
    """
    panels: list[tuple[str, list[tuple[str, str]]]] = [
        ("training loss", [("train/loss", "total"), *((f"train/{t}/loss", t) for t in TASKS)]),
        ("loss parts (DAgger)", [(f"train/{p}", p) for p in LOSS_PARTS]),
        ("MoE balance loss", [("train/balance", "balance")]),
        ("learning rate", [("train/lr", "lr")]),
    ]
    present = [(title, [(k, lbl) for k, lbl in keys if log.get(k) is not None]) for title, keys in panels]
    missing = [title for title, keys in present if not keys]
    present = [(title, keys) for title, keys in present if keys]
    if not present:
        return None, missing
    fig, axes = plt.subplots(1, len(present), figsize=(4.2 * len(present), 3.4), squeeze=False, layout="constrained")
    for ax, (title, keys) in zip(axes[0], present):
        for key, label in keys:
            _plot(ax, log, key, label, lw=2.0 if key == "train/loss" else 1.0)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
        if title == "learning rate":
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
        if len(keys) > 1:
            ax.legend(fontsize=6)
    return _save(fig, out), missing


def validation_splits(log: CsvLog) -> list[str]:
    """Splits validated during training (``{split}/{task}/sr`` columns), in file order."""
    splits: list[str] = []
    for key in log.series:
        parts = key.split("/")
        if len(parts) == 3 and parts[2] in VAL_METRICS and parts[1] in TASKS and parts[0] not in splits:
            splits.append(parts[0])
    return splits


def validation_figure(log: CsvLog, out: Path) -> Path | None:
    """Validation SR and SPL per task over steps (one row of panels per validated split), plus the selection
    score; None when the log holds no validation."""
    splits = validation_splits(log)
    if not splits:
        return None
    fig, axes = plt.subplots(len(splits), 3, figsize=(13, 3.3 * len(splits)), squeeze=False, layout="constrained")
    for row, split in zip(axes, splits):
        for ax, metric in zip(row, VAL_METRICS):
            for task in TASKS:
                _plot(ax, log, f"{split}/{task}/{metric}", task)
            ax.set_title(f"{split}: {metric.upper()} per task (%)", fontsize=9)
            ax.set_xlabel("step", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.legend(fontsize=6)
        ax = row[2]
        if not _plot(ax, log, f"{split}/score", "score", color="k"):
            ax.text(0.5, 0.5, f"no {split}/score column", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(f"{split}: selection score (mean normalised SPL)", fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
    return _save(fig, out)


def _save(fig: plt.Figure, out: Path, dpi: int = 110) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


__all__ = ["CSV_FILE", "CsvLog", "read_csv_log", "training_figure", "validation_figure", "validation_splits"]
