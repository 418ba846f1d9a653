"""The run's results file and the checkpoint-selection score.

``metrics.json`` maps ``"{split}/{task}/{metric}"`` to a number (metric names as ``samenav.score`` prints them,
rates in percent), plus ``"run"``: wall time, seed, config name, status. It is written atomically (temporary file
in the same folder, then ``os.replace``), so a reader such as ``samenav.tables`` never sees half a file and a
crash never destroys an earlier result.

Selection score (``{split}/score``): the mean over evaluated tasks of a 0-100 "normalised SPL", where 100 is a
perfect agent on every task:

* tasks with a path-efficiency metric use SPL as printed (already in [0, 100]);
* CVDN has no meaningful SPL (its goal is a region reached by dialog), so it uses goal progress normalised by the
  progress of an oracle that ends at the nearest goal viewpoint: ``100 * mean GP / mean d(start, nearest end)``.
  It can be negative (moving away from the goal), like GP itself.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from samenav.data.episode import Episode

SCORE_METRIC = "score"
RUN_KEY = "run"


def metric_key(split: str, task: str, metric: str) -> str:
    return f"{split}/{task}/{metric}"


def oracle_goal_progress(episodes: Sequence[Episode], graphs: Mapping[str, Any]) -> float:
    """Mean GP of a perfect CVDN agent: the shortest distance from start to the nearest goal viewpoint."""
    total = 0.0
    for ep in episodes:
        graph = graphs[ep.scan]
        goals = ep.goal_vps or ep.path[-1:]
        total += min(graph.distance(ep.start_vp, g) for g in goals) if goals else 0.0
    return total / max(len(episodes), 1)


def normalised_spl(task: str, metrics: Mapping[str, float], oracle_gp: float | None = None) -> float:
    """The task's 0-100 contribution to the selection score (see the module docstring)."""
    if task == "cvdn":
        gp = float(metrics.get("gp", 0.0))
        return 100.0 * gp / oracle_gp if oracle_gp and oracle_gp > 0 else 0.0
    return float(metrics.get("spl", 0.0))


def selection_score(per_task: Mapping[str, float]) -> float:
    """Mean of the per-task normalised SPLs (0 when nothing was evaluated)."""
    vals = [v for v in per_task.values() if math.isfinite(v)]
    return sum(vals) / len(vals) if vals else 0.0


def atomic_write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as JSON to ``path`` so readers see either the old file or the new one, never a partial one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, sort_keys=True, allow_nan=False, default=_json_default)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _json_default(value: Any) -> Any:
    if hasattr(value, "item"):  # numpy / torch scalars
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _finite(value: Any) -> float | None:
    """JSON has no NaN: non-finite metrics become null."""
    value = float(value)
    return value if math.isfinite(value) else None


def write_metrics(path: str | Path, metrics: Mapping[str, float], run: Mapping[str, Any]) -> Path:
    """Write ``metrics.json``: flat ``split/task/metric`` numbers plus the ``run`` record."""
    bad = [k for k in metrics if k == RUN_KEY or k.count("/") < 1]
    if bad:
        raise ValueError(f"metric keys must look like 'split/task/metric' or 'split/score', got {bad}")
    data: dict[str, Any] = {k: _finite(v) for k, v in sorted(metrics.items())}
    data[RUN_KEY] = dict(run)
    return atomic_write_json(path, data)


def mark_failed(path: str | Path, run: Mapping[str, Any], error: str) -> Path:
    """Record a failure in ``metrics.json`` without dropping metrics an earlier attempt already wrote there."""
    path = Path(path)
    old: dict[str, Any] = {}
    if path.is_file():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = {}
    metrics = {k: v for k, v in old.items() if k != RUN_KEY}
    info = {**old.get(RUN_KEY, {}), **run, "status": "failed", "error": error}
    data = {**metrics, RUN_KEY: info}
    return atomic_write_json(path, data)


def read_metrics(path: str | Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


__all__ = [
    "RUN_KEY",
    "SCORE_METRIC",
    "atomic_write_json",
    "mark_failed",
    "metric_key",
    "normalised_spl",
    "oracle_goal_progress",
    "read_metrics",
    "selection_score",
    "write_metrics",
]
