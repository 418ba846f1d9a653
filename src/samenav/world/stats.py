"""Dataset statistics of a data root (generated or real), per task and split, beside the paper's.

    python -m samenav.world.stats DIR [--json OUT.json]

Steps count the viewpoints of the reference path (the paper's "formed by 7 steps"), metres its edge lengths;
words split the instruction on whitespace (CVDN: the whole dialog text); vocabulary is distinct lower-case words.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from samenav.data.episode import Episode
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.sim.graph import Connectivity
from samenav.tasks import SPLITS, TASKS, TaskTable

PAPER = TaskTable(lambda spec: spec.paper_stats)  # the paper's dataset statistics, per task (TaskSpec.paper_stats)


@dataclass
class Row:
    task: str
    split: str
    episodes: int
    words: float
    steps: float
    steps_min: int
    steps_max: int
    metres: float
    vocab: int
    paper: str


def _metres(e: Episode, graphs: Connectivity) -> float:
    g = graphs[e.scan]
    return float(sum(g.distance(a, b) for a, b in zip(e.path, e.path[1:])))


def task_rows(task: str, layout: DataLayout, graphs: Connectivity) -> list[Row]:
    rows = []
    for split in SPLITS:
        if not layout.annotations(task, split).exists():
            continue
        eps = read_episodes(task, split, layout, graphs=graphs)
        if not eps:
            continue
        words = [len(e.instruction.split()) for e in eps]
        steps = [len(e.path) for e in eps if e.path]
        metres = [_metres(e, graphs) for e in eps if e.path]
        vocab = {w.strip(".,?!;:").lower() for e in eps for w in e.instruction.split()} - {""}
        rows.append(Row(task, split, len(eps), float(np.mean(words)), float(np.mean(steps)) if steps else 0.0,
                        min(steps, default=0), max(steps, default=0), float(np.mean(metres)) if metres else 0.0,
                        len(vocab), PAPER[task]))  # fmt: skip
    return rows


def collect(root: Path, tasks: Sequence[str] | None = None) -> list[Row]:
    layout = DataLayout(root)
    if not layout.connectivity.is_dir():
        raise FileNotFoundError(f"{root}: no connectivity folder at {layout.connectivity} (not a data root)")
    graphs = Connectivity.load(layout.connectivity)
    return [row for task in (TASKS if tasks is None else tasks) for row in task_rows(task, layout, graphs)]


def format_table(rows: Sequence[Row]) -> str:
    head = "| task | split | episodes | words | steps (min-max) | metres | vocab | paper |"
    lines = [head, "|" + "---|" * 8]
    for r in rows:
        lines.append(f"| {r.task} | {r.split} | {r.episodes} | {r.words:.1f} | {r.steps:.1f} ({r.steps_min}-"
                     f"{r.steps_max}) | {r.metres:.1f} | {r.vocab} | {r.paper} |")  # fmt: skip
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m samenav.world.stats", description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="data root (DUET layout)")
    parser.add_argument("--tasks", nargs="*", default=list(TASKS), choices=TASKS)
    parser.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    args = parser.parse_args(argv)
    try:
        rows = collect(args.root, args.tasks)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(format_table(rows))
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
