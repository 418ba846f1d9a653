"""Where pretraining's head start goes: the selection validation over fine-tuning, rows side by side.

Reads each run's `train_curve.csv` (the Lightning CSV log the table sweep copies here) and, per validation step, the
val_unseen SR of every task (`data.val_max_episodes` episodes per task and step, read from each run's `config.json`:
48 in `quick`). The interval of a gap between two rows is a two-level bootstrap: seeds drawn with replacement within
each row, then each drawn seed's episodes redrawn from its own success rate (the logs keep rates, not episodes, so
this is unpaired and so wider than the paired per-episode intervals of `python -m samenav.tables.compare`).

    python experiments/acceptance/2026-12-17-pretrained-vs-scratch/curves.py same same_wo_pretrain [more rows ...]

writes `curves.png` and `curves.md` beside this file: every row compared with each row after it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from samenav.report.curves import read_csv_log

HERE = Path(__file__).parent
TASKS = {"r2r": "R2R", "reverie": "REVERIE", "objnav": "ObjectNav"}
SPLIT = "val_unseen"
N_BOOT = 20_000


def row_curves(row: str) -> dict[str, dict[int, list[float]]]:
    """``{task: {step: [SR of each seed]}}`` over the row's seed folders."""
    seeds = sorted((HERE / row).glob("seed*/train_curve.csv"))
    if not seeds:
        raise SystemExit(f"{HERE / row}: no seed*/train_curve.csv")
    curves: dict[str, dict[int, list[float]]] = {t: {} for t in TASKS}
    for path in seeds:
        log = read_csv_log(path)
        if log.problems:
            raise SystemExit("\n".join(log.problems))
        for task in TASKS:
            series = log.get(f"{SPLIT}/{task}/sr")
            if series is None:
                raise SystemExit(f"{path}: no {SPLIT}/{task}/sr column")
            for step, sr in zip(*series):
                curves[task].setdefault(int(step), []).append(float(sr))
    return curves


def selection_episodes(rows: list[str]) -> int:
    """Episodes per task of each selection validation (``data.val_max_episodes``), one number for every run."""
    counts = {json.loads(path.read_text())["data"]["val_max_episodes"]: path
              for row in rows for path in sorted((HERE / row).glob("seed*/config.json"))}  # fmt: skip
    if len(counts) != 1 or None in counts:
        raise SystemExit(f"data.val_max_episodes must be one number in every run, got {sorted(map(str, counts))} "
                         f"(e.g. {', '.join(str(p) for p in counts.values())})")  # fmt: skip
    return next(iter(counts))


def boot_means(srs: list[float], episodes: int, rng: np.random.Generator) -> np.ndarray:
    """Bootstrap replicates of a row's mean SR: seeds resampled, then each seed's episodes from its rate."""
    p = np.asarray(srs) / 100.0
    picks = rng.integers(0, len(p), size=(N_BOOT, len(p)))
    return 100.0 * rng.binomial(episodes, p[picks]).mean(axis=1) / episodes


def gap(a: list[float], b: list[float], episodes: int, rng: np.random.Generator) -> tuple[float, float, float]:
    reps = boot_means(a, episodes, rng) - boot_means(b, episodes, rng)
    lo, hi = np.percentile(reps, [2.5, 97.5])
    return float(np.mean(a) - np.mean(b)), float(lo), float(hi)


def comparison(curves: dict[str, dict[str, dict[int, list[float]]]], ref: str, other: str, steps: list[int],
               episodes: int, rng: np.random.Generator) -> list[str]:
    """The markdown table of ``ref`` against ``other``: per step and task, both means and the gap's interval."""
    n_ref, n_other = (len(curves[r]["r2r"][steps[0]]) for r in (ref, other))
    lines = [f"### `{ref}` ({n_ref} seeds) against `{other}` ({n_other} seeds)", "",
              "| step | " + " | ".join(f"{name} SR" for name in TASKS.values()) + " |",
              "|---" * (len(TASKS) + 1) + "|"]
    for step in steps:
        cells = []
        for task in TASKS:
            a, b = curves[ref][task][step], curves[other][task][step]
            g, lo, hi = gap(a, b, episodes, rng)
            mark = "**" if lo > 0 or hi < 0 else ""
            cells.append(f"{np.mean(a):.1f} / {np.mean(b):.1f}, {mark}{g:+.1f} [{lo:+.1f}, {hi:+.1f}]{mark}")
        lines.append(f"| {step + 1} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rows", nargs="+", help="row folders beside this script")
    rows = parser.parse_args().rows
    curves = {row: row_curves(row) for row in rows}
    episodes = selection_episodes(rows)
    rng = np.random.default_rng(0)
    steps = sorted(set.intersection(*(set(curves[r][t]) for r in rows for t in TASKS)))

    lines = [f"Selection validation ({SPLIT}, {episodes} episodes per task and step), SR mean over seeds; "
             "gap = the first row minus the second, 95 % interval (seeds and episodes, unpaired).", ""]
    for i, ref in enumerate(rows):
        for other in rows[i + 1:]:
            lines += comparison(curves, ref, other, steps, episodes, rng)
    (HERE / "curves.md").write_text("\n".join(lines))

    fig, axes = plt.subplots(1, len(TASKS), figsize=(4.2 * len(TASKS), 3.3), layout="constrained")
    for ax, (task, name) in zip(axes, TASKS.items()):
        for i, row in enumerate(rows):
            color = f"C{i}"
            xs = sorted(curves[row][task])
            for s in xs:
                ax.scatter([s + 1] * len(curves[row][task][s]), curves[row][task][s], s=6, color=color, alpha=0.35)
            ax.plot([s + 1 for s in xs], [np.mean(curves[row][task][s]) for s in xs], color=color, marker=".",
                    label=f"{row} ({len(curves[row][task][xs[0]])} seeds)")
        ax.set_title(f"{name}: {SPLIT} SR over fine-tuning", fontsize=9)
        ax.set_xlabel("fine-tuning step", fontsize=8)
        ax.set_ylabel("SR (%)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    fig.savefig(HERE / "curves.png", dpi=110)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
