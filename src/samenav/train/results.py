"""The run's results file and the checkpoint-selection score.

``metrics.json`` maps ``"{split}/{task}/{metric}"`` to a number (metric names as ``samenav.score`` prints them,
rates in percent), plus ``"run"``: wall time, seed, config name, status. It is written atomically (temporary file
in the same folder, then ``os.replace``), so a reader such as ``samenav.tables`` never sees half a file and a
crash never destroys an earlier result.

Selection score (``{split}/score``): the mean over evaluated tasks of a 0-100 "normalised SPL", where 100 is a
perfect agent on every task:

* tasks with a path-efficiency metric use SPL as printed (already in [0, 100]);
* CVDN (``TaskSpec.selection = "goal_progress"``) has no meaningful SPL (its goal is a region reached by dialog),
  so it uses goal progress normalised by the progress of an oracle that ends at the nearest goal viewpoint:
  ``100 * mean GP / mean d(start, nearest end)``. It can be negative (moving away from the goal), like GP itself.

Provenance (:func:`provenance`, in ``run``): a run is a function of (code, config, seed), so its record names all
three — the code version (:func:`code_version`), the full composed config with its hash (:func:`config_hash`), the
seed — plus the budget kind (``steps``, or ``time`` for a wall-clock budget, which the tables refuse) and the machine
(:func:`machine_info`). ``episodes.jsonl.gz`` beside ``metrics.json`` holds one line per evaluated episode
(:func:`write_episodes`), in the units of ``metrics.json``, so its means are the metrics (:func:`check_episodes`).
"""

from __future__ import annotations

import functools
import gzip
import hashlib
import io
import json
import math
import os
import platform
import subprocess
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from samenav.atomic import atomic_write_json, write_atomically
from samenav.atomic import json_default as _json_default
from samenav.data.episode import Episode
from samenav.tasks import get_task

SCORE_METRIC = "score"
RUN_KEY = "run"
EPISODES_FILE = "episodes.jsonl.gz"
EPISODE_FIELDS = ("split", "task", "instr_id")  # every other field of an episode line is a metric
UNKNOWN = "unknown"
BUDGETS = ("steps", "time")
CODE_PATHS = ("src", "conf", "pyproject.toml")  # what decides a run's numbers (experiments/ holds results)
ROOT = Path(__file__).resolve().parents[3]  # the checkout of an editable install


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
    if get_task(task).selection == "goal_progress":
        gp = float(metrics.get("gp", 0.0))
        return 100.0 * gp / oracle_gp if oracle_gp and oracle_gp > 0 else 0.0
    return float(metrics.get("spl", 0.0))


def selection_score(per_task: Mapping[str, float]) -> float:
    """Mean of the per-task normalised SPLs (0 when nothing was evaluated)."""
    vals = [v for v in per_task.values() if math.isfinite(v)]
    return sum(vals) / len(vals) if vals else 0.0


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


# -- provenance ----------------------------------------------------------------------------------------------------
def _git(*args: str, cwd: Path = ROOT) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=20, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


@functools.cache
def code_version(root: Path = ROOT) -> dict[str, Any] | str:
    """``{"commit", "dirty", "version"}`` of the checkout, or ``"unknown"`` outside a git checkout.

    ``dirty``: uncommitted changes to the code or configs (:data:`CODE_PATHS`; results under ``experiments/`` do not
    count, or the tables would mark their own index dirty). ``version`` is what tables compare: the short commit,
    and for a dirty tree ``+dirty.<hash of the diff>`` so two different uncommitted edits are not one version."""
    commit = _git("rev-parse", "HEAD", cwd=root)
    if not commit or not commit.strip():
        return UNKNOWN
    commit = commit.strip()
    status = _git("status", "--porcelain", "--", *CODE_PATHS, cwd=root)
    dirty = bool(status and status.strip())
    version = commit[:12]
    if dirty:
        diff = (_git("diff", "HEAD", "--", *CODE_PATHS, cwd=root) or "") + (status or "")
        version += "+dirty." + hashlib.sha256(diff.encode()).hexdigest()[:8]
    return {"commit": commit, "dirty": dirty, "version": version}


def version_label(code: Any) -> str:
    """The comparable version string of a record's ``code`` field (``unknown`` when absent or outside git)."""
    if isinstance(code, Mapping) and code.get("version"):
        return str(code["version"])
    return UNKNOWN if not code or isinstance(code, Mapping) else str(code)


def config_hash(config: Any) -> str:
    """SHA-256 of the config as canonical JSON (sorted keys, no spaces): equal configs, equal hashes."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()


def budget_kind(max_time: Any) -> str:
    """``time`` when the trainer has a wall-clock limit (``trainer.max_time``: its step count depends on the
    machine), else ``steps``."""
    return "time" if max_time not in (None, "", 0) else "steps"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or UNKNOWN


def matmul_gflops(size: int = 256, budget_s: float = 0.25) -> float:
    """fp32 matmul throughput (GFLOP/s, best of repeats) in at most about ``budget_s`` seconds: a rough speed of
    this machine at the moment the run starts (another job on the same cores shows up here)."""
    import torch

    a, b = torch.randn(size, size), torch.randn(size, size)
    torch.mm(a, b)  # warm up
    best, deadline = float("inf"), time.perf_counter() + budget_s
    while True:
        t0 = time.perf_counter()
        for _ in range(4):
            torch.mm(a, b)
        best = min(best, (time.perf_counter() - t0) / 4)
        if time.perf_counter() > deadline:
            break
    return round(2 * size**3 / best / 1e9, 1)


def machine_info() -> dict[str, Any]:
    """CPU model, cores (all, and those this process may use), fp32 matmul GFLOP/s, GPU name (None without one)."""
    import torch

    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {"host": platform.node(), "cpu": _cpu_model(), "cores": os.cpu_count(), "usable_cores": usable,
            "torch_threads": torch.get_num_threads(), "matmul_fp32_gflops": matmul_gflops(), "gpu": gpu}  # fmt: skip


def provenance(config: Mapping[str, Any], seed: int, max_time: Any) -> dict[str, Any]:
    """The ``run`` fields that say what produced the numbers: code, config and its hash, seed, budget, machine."""
    return {"code": code_version(), "config": dict(config), "config_hash": config_hash(dict(config)),
            "seed": int(seed), "budget": budget_kind(max_time), "machine": machine_info()}  # fmt: skip


def check_config_hash(run: Mapping[str, Any], where: str) -> None:
    """A record whose ``config_hash`` is not the hash of its ``config`` was edited or damaged: ValueError."""
    if "config_hash" not in run and "config" not in run:
        return
    if not isinstance(run.get("config"), Mapping) or not isinstance(run.get("config_hash"), str):
        raise ValueError(f"{where}: run.config and run.config_hash must both be present (a mapping and a string)")
    if config_hash(run["config"]) != run["config_hash"]:
        raise ValueError(f"{where}: run.config_hash {run['config_hash'][:12]}... is not the hash of run.config "
                         f"({config_hash(run['config'])[:12]}...): the record was edited or damaged")  # fmt: skip


# -- per-episode results -------------------------------------------------------------------------------------------
def episode_rows(split: str, task: str, rows: Iterable[Mapping[str, Any]], metrics: Sequence[str],
                 rates: Iterable[str]) -> list[dict[str, Any]]:  # fmt: skip
    """Per-episode lines for one split and task, rates x 100 (the units of ``metrics.json``, so means agree)."""
    rate_set = frozenset(rates)
    out = []
    for row in rows:
        line: dict[str, Any] = {"split": split, "task": task, "instr_id": str(row["instr_id"])}
        for m in metrics:
            value = float(row[m])
            line[m] = _finite(value * 100 if m in rate_set else value)
        out.append(line)
    return out


def write_episodes(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write per-episode lines as gzipped JSON lines, atomically and reproducibly (no timestamp in the gzip header)."""
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0) as gz:
        for row in rows:
            gz.write((json.dumps(row, sort_keys=True, allow_nan=False, separators=(",", ":")) + "\n").encode())
    return write_atomically(path, lambda f: f.write(buf.getvalue()))


def read_episodes(path: str | Path) -> list[dict[str, Any]]:
    """The lines of an ``episodes.jsonl.gz``; ValueError naming the file and line for a malformed one."""
    path = Path(path)
    out = []
    try:
        with gzip.open(path, "rt") as f:
            for i, line in enumerate(f, 1):
                try:
                    row = json.loads(line)
                except json.JSONDecodeError as e:
                    raise ValueError(f"{path}: line {i}: not JSON ({e})") from None
                if not isinstance(row, dict) or any(not isinstance(row.get(k), str) for k in EPISODE_FIELDS):
                    raise ValueError(f"{path}: line {i}: expected an object with string fields "
                                     f"{', '.join(EPISODE_FIELDS)}")  # fmt: skip
                out.append(row)
    except (OSError, EOFError, gzip.BadGzipFile) as e:
        raise ValueError(f"{path}: unreadable ({e})") from None
    return out


def episode_means(rows: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """``split/task/metric`` -> mean over the episodes (what ``metrics.json`` must hold)."""
    sums: dict[str, list[float]] = {}
    for row in rows:
        for k, v in row.items():
            if k not in EPISODE_FIELDS and v is not None:
                sums.setdefault(metric_key(row["split"], row["task"], k), []).append(float(v))
    return {k: math.fsum(v) / len(v) for k, v in sums.items()}


def check_episodes(rows: Iterable[Mapping[str, Any]], metrics: Mapping[str, Any], where: str,
                   tol: float = 1e-6) -> None:  # fmt: skip
    """ValueError naming the first ``split/task/metric`` whose per-episode mean is not ``metrics.json``'s."""
    for key, mean in sorted(episode_means(rows).items()):
        have = metrics.get(key)
        if not isinstance(have, int | float) or isinstance(have, bool):
            raise ValueError(f"{where}: per-episode results have {key} but metrics.json does not")
        if abs(float(have) - mean) > tol * max(1.0, abs(mean)):
            raise ValueError(f"{where}: {key}: the per-episode mean is {mean:.6g} but metrics.json says {have:.6g}")


__all__ = [
    "BUDGETS",
    "EPISODES_FILE",
    "RUN_KEY",
    "SCORE_METRIC",
    "UNKNOWN",
    "atomic_write_json",
    "budget_kind",
    "check_config_hash",
    "check_episodes",
    "code_version",
    "config_hash",
    "episode_means",
    "episode_rows",
    "machine_info",
    "mark_failed",
    "matmul_gflops",
    "metric_key",
    "normalised_spl",
    "oracle_goal_progress",
    "provenance",
    "read_episodes",
    "read_metrics",
    "selection_score",
    "version_label",
    "write_episodes",
    "write_metrics",
]
