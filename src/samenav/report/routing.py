"""Expert usage of a run's routers (the statistics the trainer writes) and its figure: the share of selections per
task and expert, and per navigation step. The run report draws it for one run, the tables for a row's seeds merged.

matplotlib runs on the Agg backend (no display needed in CI or on a cluster node).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

# What the trainer writes into a run folder, best first: the final evaluation of the selected checkpoint, then the last
# validation during training (``{"step": N, "counts": ...}``).
ROUTING_STATS_FILES = ("routing_eval.json", "routing_val.json")


@dataclass(frozen=True)
class RoutingStats:
    """Expert selections per (task, branch): ``usage[(task, branch)]`` is a (steps, experts) array of counts."""

    num_experts: int
    usage: Mapping[tuple[str, str], np.ndarray]

    @property
    def tasks(self) -> list[str]:
        return sorted({t for t, _ in self.usage})

    @property
    def branches(self) -> list[str]:
        return sorted({b for _, b in self.usage})

    def per_task(self, branch: str) -> np.ndarray:
        """(tasks, experts) share of selections, each row summing to 1 (zero rows stay zero)."""
        rows = [self.usage.get((t, branch), np.zeros((1, self.num_experts))).sum(0) for t in self.tasks]
        m = np.asarray(rows, dtype=np.float64)
        return m / np.maximum(m.sum(1, keepdims=True), 1e-12)

    def per_step(self, task: str, branch: str) -> np.ndarray:
        """(steps, experts) share of selections at each navigation step."""
        m = np.asarray(self.usage[(task, branch)], dtype=np.float64)
        return m / np.maximum(m.sum(1, keepdims=True), 1e-12)


def parse_routing_stats(data: Mapping[str, Any]) -> RoutingStats:
    """Routing statistics JSON -> :class:`RoutingStats`.

    Two forms are read: what the trainer writes (``samenav.train.routing_stats.RoutingStats.to_json``),
    ``{task: {router: {"per_step": [[count per expert] per step], "usage": [...]}}}``, and the explicit
    ``{"num_experts": E, "tasks": {task: {branch: [[count per expert] per step]}}}``, where a task may map directly
    to the (steps, experts) list when the model has one router (branch ``"all"``).
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"routing stats: expected a JSON object, got {type(data).__name__}")
    if isinstance(data.get("counts"), Mapping):  # routing_val.json / routing_train.json
        data = data["counts"]
    tasks = data["tasks"] if isinstance(data.get("tasks"), Mapping) else data
    usage: dict[tuple[str, str], np.ndarray] = {}
    for task, per_branch in tasks.items():
        if task == "num_experts":
            continue
        branches = per_branch if isinstance(per_branch, Mapping) else {"all": per_branch}
        for branch, counts in branches.items():
            if isinstance(counts, Mapping):
                if "per_step" not in counts:
                    raise ValueError(f"routing stats {task}/{branch}: expected a 'per_step' list, got {list(counts)}")
                counts = counts["per_step"]
            arr = np.asarray(counts, dtype=np.float64)
            if arr.size == 0:
                continue  # a router that never routed an active sample of this task
            if arr.ndim != 2:
                raise ValueError(f"routing stats {task}/{branch}: expected steps x experts, got shape {arr.shape}")
            usage[(task, branch)] = arr
    if not usage:
        raise ValueError("routing stats: no task has any counts")
    num = int(data.get("num_experts") or next(iter(usage.values())).shape[1])
    bad = {k: a.shape for k, a in usage.items() if a.shape[1] != num}
    if bad:
        raise ValueError(f"routing stats: {num} experts expected, got {bad}")
    return RoutingStats(num, usage)


def load_routing_stats(path: Path) -> RoutingStats:
    try:
        return parse_routing_stats(json.loads(Path(path).read_text()))
    except (ValueError, KeyError) as e:  # JSONDecodeError is a ValueError
        raise ValueError(f"{path}: {e}") from e


def find_routing_stats(run_dir: Path) -> Path | None:
    """The best routing-statistics file a run folder has (see ``ROUTING_STATS_FILES``), or None."""
    return next((Path(run_dir) / f for f in ROUTING_STATS_FILES if (Path(run_dir) / f).is_file()), None)


def routing_figure(stats: RoutingStats, path: Path, title: str = "") -> Path:
    """Expert usage: per branch, a task x expert heat map, then one step x expert heat map per task."""
    branches, tasks = stats.branches, stats.tasks
    ncols = 1 + len(tasks)
    fig, axes = plt.subplots(
        len(branches), ncols, figsize=(2.6 * ncols + 1, 2.8 * len(branches) + 0.6), squeeze=False, layout="constrained"
    )
    experts = np.arange(stats.num_experts)
    for bi, branch in enumerate(branches):
        ax = axes[bi, 0]
        im = ax.imshow(stats.per_task(branch), aspect="auto", vmin=0, vmax=1, cmap="viridis")
        ax.set_yticks(range(len(tasks)), tasks, fontsize=7)
        ax.set_xticks(experts, experts, fontsize=7)
        ax.set_title(f"{branch}: usage per task", fontsize=8)
        ax.set_xlabel("expert", fontsize=7)
        for ti, task in enumerate(tasks, start=1):
            ax = axes[bi, ti]
            if (task, branch) not in stats.usage:
                ax.axis("off")
                continue
            ax.imshow(stats.per_step(task, branch), aspect="auto", vmin=0, vmax=1, cmap="viridis")
            ax.set_title(f"{branch}: {task} per step", fontsize=8)
            ax.set_xticks(experts, experts, fontsize=7)
            ax.set_xlabel("expert", fontsize=7)
            ax.set_ylabel("step", fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
    fig.colorbar(im, ax=axes, shrink=0.8, label="share of top-k selections")
    if title:
        fig.suptitle(title, fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def merge_routing_stats(stats: Sequence[RoutingStats]) -> RoutingStats:
    """Sum counts over seeds (steps padded with zeros to the longest run)."""
    if not stats:
        raise ValueError("no routing stats to merge")
    num = stats[0].num_experts
    keys = sorted({k for s in stats for k in s.usage})
    merged: dict[tuple[str, str], np.ndarray] = {}
    for k in keys:
        arrays = [s.usage[k] for s in stats if k in s.usage]
        steps = max(a.shape[0] for a in arrays)
        merged[k] = sum(np.pad(a, ((0, steps - a.shape[0]), (0, 0))) for a in arrays)
    return RoutingStats(num, merged)
