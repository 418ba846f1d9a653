"""Collect the runs of a table: ``metrics.json`` per row and seed -> mean ± std per cell, row status, claims.

Run directories are ``<runs_root>/<profile>/<table>/<row>/seed<N>/``. A run counts as finished when its
``metrics.json`` (written by ``python -m samenav.train``) exists and does not record a failure; ``run.json`` (written
by ``reproduce``) records the command, exit status, wall time and, for a failed run, the reason. Nothing here invents
a number: a cell without a run says so.

A finished run is *refused* (shown as failed with the reason, never averaged in, and not retrained unless
``force=true``: the record is evidence to inspect, not to overwrite) when its record says it trained on a wall-clock
budget (``budget: time``: its step count depends on the machine), when its ``config_hash`` is not the hash of its
``config``, or when its ``episodes.jsonl.gz`` does not average to its ``metrics.json``. A table whose runs come from
different code versions is refused as a whole unless ``allow_mixed_versions`` (then it names the versions).

Run folders (checkpoints, logs) stay on the machine that trained them; the table JSON files under
``experiments/results/<profile>/`` are what gets committed. A (row, seed) whose run folder is absent but which such a
file records (finished, or failed with its reason) is read from that record (:func:`recorded_runs`), so re-rendering
on another checkout never drops a row that was already measured.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from samenav.tables.claims import ClaimResult, check_claims
from samenav.tables.spec import PaperNumber, Row, TableSpec, source
from samenav.tables.stats import Sample, Verdict, episode_sample, judge
from samenav.train.results import (
    EPISODES_FILE,
    check_config_hash,
    check_episodes,
    read_episodes,
    version_label,
)

METRICS_FILE = "metrics.json"
RUN_FILE = "run.json"
_FAILED = frozenset({"failed", "error", "crashed"})
_UNFINISHED = frozenset({"running", "started", "interrupted"})
_WALL_KEYS = ("wall_time_s", "wall_time", "time_s", "elapsed_s", "train_time_s")
NOT_RECORDED = "not recorded"  # the code version of a run whose record predates it


class MixedVersionsError(ValueError):
    """A table's runs come from different code versions (and ``allow_mixed_versions`` is off)."""


def run_dir(runs_root: Path, profile: str, table: str, row: str, seed: int) -> Path:
    """Where one (row, seed) run of a profile lives."""
    return Path(runs_root) / profile / table / row / f"seed{seed}"


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}/{k}" if prefix else str(k)
        if isinstance(v, Mapping):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def read_metrics(path: Path) -> tuple[dict[str, float], dict[str, Any]]:
    """``metrics.json`` -> (``split/task/metric`` -> number, run info).

    Accepts the flat form (``{"val_unseen/r2r/sr": 71.0, "seed": 0, ...}``), nested splits/tasks, or a ``metrics``
    mapping beside an ``info``/``run`` mapping, so the table code does not break when the writer groups keys.
    """
    data = json.loads(Path(path).read_text())
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    metrics_part = data.get("metrics") if isinstance(data.get("metrics"), Mapping) else None
    info: dict[str, Any] = {}
    for name in ("info", "run"):
        if isinstance(data.get(name), Mapping):
            info.update(data[name])
    # the run record (config, machine, ...) is not metrics, however deep its keys
    flat = _flatten(metrics_part if metrics_part is not None else {k: v for k, v in data.items()
                                                                   if k not in ("info", "run")})  # fmt: skip
    metrics: dict[str, float] = {}
    for k, v in flat.items():
        is_number = isinstance(v, int | float) and not isinstance(v, bool)
        if k.count("/") == 2 and is_number:
            metrics[k] = float(v)
        elif "/" not in k:
            info.setdefault(k, v)
    if metrics_part is not None:
        info.update({k: v for k, v in data.items() if k not in ("metrics", "info", "run")})
    return metrics, info


def wall_time(info: Mapping[str, Any], record: Mapping[str, Any]) -> float | None:
    """The run's wall time in seconds: the training run's own figure, else what ``reproduce`` measured."""
    for src in (info, record):
        for k in _WALL_KEYS:
            v = src.get(k)
            if isinstance(v, int | float) and not isinstance(v, bool):
                return float(v)
    return None


@dataclass(frozen=True)
class SeedRun:
    """One (row, seed) run as found on disk."""

    seed: int
    path: Path
    status: str  # "done" | "failed" | "missing"
    metrics: Mapping[str, float] = field(default_factory=dict)
    info: Mapping[str, Any] = field(default_factory=dict)
    record: Mapping[str, Any] = field(default_factory=dict)
    reason: str | None = None
    refused: bool = False  # finished, but its record cannot enter a table (see the module docstring)
    episodes: Mapping[str, Mapping[str, float]] | None = None  # split/task/metric -> instr_id -> value

    @property
    def wall_time_s(self) -> float | None:
        return wall_time(self.info, self.record)

    @property
    def code(self) -> str:
        """The code version label the run recorded (its own record, else ``reproduce``'s ``run.json``)."""
        for src in (self.info, self.record):
            if src.get("code") is not None:
                return version_label(src["code"])
        return NOT_RECORDED

    def sample(self, key: str) -> Sample:
        """The run's mean on ``key`` with its per-episode values where recorded."""
        return episode_sample(self.metrics[key], (self.episodes or {}).get(key))

    @property
    def init(self) -> dict[str, Any] | None:
        """What the run's weights started from: ``reproduce``'s record (``mode`` pretrained | none, the checkpoint and
        its pretraining config key), else the run's own config (``init_from``); None where neither says. The text
        encoder's start (``model.text_init``) is added from the run's config where it has one."""
        config = self.info.get("config")
        config = config if isinstance(config, Mapping) else None
        if isinstance(self.record.get("init"), Mapping):
            out = dict(self.record["init"])
        elif config is not None and "init_from" in config:
            start = config.get("init_from")
            out = {"mode": "none"} if start is None else {"mode": "checkpoint", "checkpoint": str(start)}
        else:
            return None
        model = config.get("model") if config is not None else None
        if isinstance(model, Mapping) and "text_init" in model:
            out.setdefault("text_init", model["text_init"])
        return out

    @property
    def recorded_in(self) -> str | None:
        """The results file this run was read from when its run folder is absent; None for a run read from disk."""
        return self.record.get("recorded_in")


def read_run(path: Path, seed: int) -> SeedRun:
    """Read one run directory.

    Finished = ``metrics.json`` exists and its run record does not say ``failed`` (the trainer records failures
    there) or ``running`` (a killed run). A corrupt ``metrics.json`` makes the run failed, with the parse error.
    """
    path = Path(path)
    record: dict[str, Any] = {}
    if (path / RUN_FILE).exists():
        try:
            record = json.loads((path / RUN_FILE).read_text())
        except json.JSONDecodeError as e:
            record = {"status": "failed", "reason": f"unreadable {RUN_FILE}: {e}"}
    if (path / METRICS_FILE).exists():
        try:
            metrics, info = read_metrics(path / METRICS_FILE)
        except (ValueError, json.JSONDecodeError) as e:
            return SeedRun(seed, path, "failed", record=record, reason=f"unreadable {METRICS_FILE}: {e}")
        status = str(info.get("status", "done")).lower()
        if status not in _FAILED and status not in _UNFINISHED:
            try:
                episodes = _checked_episodes(path, metrics, info)
            except ValueError as e:
                return SeedRun(seed, path, "failed", metrics, info, record, f"refused: {e}", refused=True)
            return SeedRun(seed, path, "done", metrics, info, record, episodes=episodes)
        if status in _FAILED:
            parts = [str(x) for x in (info.get("error"), record.get("reason")) if x]
            reason = "\n".join(parts) or "the training run marked itself failed"
            return SeedRun(seed, path, "failed", metrics, info, record, reason)
        # killed mid-run: not finished, so it is run again
        return SeedRun(seed, path, "missing", metrics, info, record)
    if record.get("status") == "failed":
        return SeedRun(seed, path, "failed", record=record, reason=str(record.get("reason") or "failed"))
    return SeedRun(seed, path, "missing", record=record)


def _checked_episodes(path: Path, metrics: Mapping[str, float], info: Mapping[str, Any]) -> dict[str, dict[str, float]]:
    """Per-episode values of a finished run by key and instr_id ({} when it wrote none), after the checks that
    refuse a record: its budget, its config hash, and that its episodes average to its metrics."""
    where = str(path / METRICS_FILE)
    if info.get("budget") == "time":
        raise ValueError(f"{where}: trained on a wall-clock budget (run.budget: time), so its step count depends on "
                         f"the machine; tables take step-budgeted runs only (trainer.max_time=null)")  # fmt: skip
    check_config_hash(info, where)
    file = path / EPISODES_FILE
    if not file.is_file():
        return {}
    rows = read_episodes(file)
    check_episodes(rows, metrics, str(file))
    out: dict[str, dict[str, float]] = {}
    for row in rows:
        for k, v in row.items():
            if k not in ("split", "task", "instr_id") and v is not None:
                out.setdefault(f"{row['split']}/{row['task']}/{k}", {})[row["instr_id"]] = float(v)
    return out


Recorded = Mapping[tuple[str, str, int], SeedRun]  # (table, row, seed) of a run row -> its recorded run


def _results_error(path: Path, what: str) -> ValueError:
    return ValueError(f"{path}: {what}; fix the file or move it away (it is rewritten from the runs on disk)")


def _read_results(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise _results_error(path, f"unreadable results file ({e})") from e
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise _results_error(path, "expected a table's JSON object with a 'rows' list")
    return data


def recorded_runs(results_dir: Path, specs: Mapping[str, TableSpec], runs_root: Path, profile: str) -> Recorded:
    """Runs recorded in ``results_dir/<table>.json`` files (finished, or failed with the reason), keyed by
    (table, row, seed) of the run row.

    A run is taken from its own table's file, and only while the overrides recorded there are still the spec's (a
    changed row is not the row that was measured); tables that reuse the row add the metrics of their own columns.
    A seed's value of a cell is ``values[i]`` for the i-th seed of ``seeds_done`` (how :func:`collect_table` writes
    them); the row's mean wall time stands for each of its seeds.
    """
    found: dict[tuple[str, str, int], SeedRun] = {}  # the Recorded mapping being built
    extra: list[tuple[tuple[str, str, int], dict[str, float]]] = []
    for table_id, spec in specs.items():
        path = Path(results_dir) / f"{table_id}.json"
        if not path.is_file():
            continue
        by_id = {r.id: r for r in spec.rows}
        for entry in _read_results(path)["rows"]:
            try:
                rid, seeds, cells = entry["id"], [int(s) for s in entry["seeds_done"]], entry["cells"]
                row = by_id.get(rid)
                src = None if row is None else source(spec, row)
                if src is None or entry["source"] != "/".join(src) or list(entry["overrides"]) != list(row.overrides):
                    continue
                per_seed: list[dict[str, float]] = [{} for _ in seeds]
                for key, cell in cells.items():
                    values = cell["values"]
                    if len(values) == len(seeds):  # otherwise which seed lacks the key is not recorded
                        for m, v in zip(per_seed, values):
                            m[key] = float(v)
                wall = entry.get("wall_time_s")
                failures = {int(k): str(v) for k, v in entry.get("failures", {}).items()}
                codes = {int(k): str(v) for k, v in entry.get("code", {}).items()}
                inits = {int(k): dict(v) for k, v in (entry.get("init") or {}).get("runs", {}).items()}
            except (KeyError, TypeError, ValueError) as e:
                raise _results_error(path, f"row {entry.get('id', '?')!r}: malformed ({type(e).__name__}: {e})") from e
            if src != (table_id, rid):  # a reusing table: only its own columns' metrics
                extra += [((*src, seed), metrics) for seed, metrics in zip(seeds, per_seed)]
                continue
            for seed, metrics in zip(seeds, per_seed):
                record = {"recorded_in": str(path), "wall_time_s": wall,
                          **({"code": codes[seed]} if codes.get(seed, NOT_RECORDED) != NOT_RECORDED else {}),
                          **({"init": inits[seed]} if seed in inits else {})}
                found[(*src, seed)] = SeedRun(seed, run_dir(runs_root, profile, *src, seed), "done", metrics,
                                              record=record)  # fmt: skip
            for seed, reason in failures.items():
                record = {"recorded_in": str(path), "status": "failed", "reason": reason}
                found[(*src, seed)] = SeedRun(seed, run_dir(runs_root, profile, *src, seed), "failed",
                                              record=record, reason=reason)  # fmt: skip
    for key, metrics in extra:
        if key in found and found[key].status == "done":
            found[key] = replace(found[key], metrics={**metrics, **found[key].metrics})
    return found


def find_run(
    runs_root: Path, profile: str, src: tuple[str, str], seed: int, recorded: Recorded | None = None
) -> SeedRun:
    """The run of ``src`` at ``seed``: its run folder, or its record where the folder is absent (or empty)."""
    path = run_dir(runs_root, profile, *src, seed)
    if recorded and (*src, seed) in recorded and not (path.is_dir() and any(path.iterdir())):
        return recorded[(*src, seed)]
    return read_run(path, seed)


def mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (ddof = 1; None for a single seed, which has no spread)."""
    n = len(values)
    mean = math.fsum(values) / n
    if n < 2:
        return mean, None
    return mean, math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))


@dataclass(frozen=True)
class Cell:
    """One table cell: our mean ± std over finished seeds beside the paper's number.

    ``status``: ``ok`` (numbers), ``no_run`` (the row has no finished run), ``absent`` (finished runs wrote no such
    key), ``pending`` (absent because the capability does not exist yet; ``note`` says which), ``paper_only``.
    """

    key: str
    status: str
    paper: PaperNumber | None
    zero_shot: bool = False
    mean: float | None = None
    std: float | None = None
    n: int = 0
    values: tuple[float, ...] = ()
    note: str | None = None


@dataclass(frozen=True)
class RowResult:
    """A row's runs and cells. ``status``: done, partial (some seeds failed or missing), failed, missing, paper."""

    row: Row
    status: str
    source: tuple[str, str] | None
    runs: tuple[SeedRun, ...]
    cells: tuple[Cell, ...]

    @property
    def seeds_done(self) -> tuple[int, ...]:
        return tuple(r.seed for r in self.runs if r.status == "done")

    @property
    def failures(self) -> dict[int, str]:
        return {r.seed: r.reason or "failed" for r in self.runs if r.status == "failed"}

    @property
    def wall_time_s(self) -> float | None:
        """Mean wall time per finished seed."""
        times = [t for r in self.runs if r.status == "done" and (t := r.wall_time_s) is not None]
        return math.fsum(times) / len(times) if times else None

    def mean(self, key: str) -> float | None:
        cell = next((c for c in self.cells if c.key == key), None)
        return cell.mean if cell is not None else None


@dataclass(frozen=True)
class TableResult:
    """Everything a renderer needs for one table."""

    spec: TableSpec
    profile: str
    seeds: tuple[int, ...]
    rows: tuple[RowResult, ...]
    claims: tuple[ClaimResult, ...]
    paper_claims: tuple[ClaimResult, ...]
    verdicts: tuple[Verdict, ...] = ()  # one per claim: the interval verdict (samenav.tables.stats)
    versions: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # code version -> "row seed N" runs

    @property
    def wall_time_s(self) -> float:
        """Total wall time of the runs this table trained itself (reused rows are counted where they are trained)."""
        return math.fsum(
            t for rr in self.rows if rr.row.runs for r in rr.runs if r.status == "done" and (t := r.wall_time_s)
        )


def _row_status(row: Row, runs: Sequence[SeedRun]) -> str:
    if row.paper_only:
        return "paper"
    states = {r.status for r in runs}
    if states == {"done"}:
        return "done"
    if "done" in states:
        return "partial"
    return "failed" if "failed" in states else "missing"


def _cells(spec: TableSpec, row: Row, runs: Sequence[SeedRun]) -> tuple[Cell, ...]:
    done = [r for r in runs if r.status == "done"]
    cells = []
    for col, paper in zip(spec.columns, row.paper):
        key = col.key_for(row)
        zs = col.task_for(row) in row.zero_shot or "all" in row.zero_shot
        if row.paper_only:
            cells.append(Cell(key, "paper_only", paper, zs))
            continue
        if not done:
            cells.append(Cell(key, "no_run", paper, zs, note=col.pending))
            continue
        values = tuple(r.metrics[key] for r in done if key in r.metrics)
        if not values:
            status = "pending" if col.pending else "absent"
            cells.append(Cell(key, status, paper, zs, note=col.pending or f"no {key} in {METRICS_FILE}"))
            continue
        mean, std = mean_std(values)
        note = None if len(values) == len(done) else f"{len(done) - len(values)} finished seed(s) lack {key}"
        cells.append(Cell(key, "ok", paper, zs, mean, std, len(values), values, note))
    return tuple(cells)


def code_versions(rows: Sequence[RowResult]) -> dict[str, tuple[str, ...]]:
    """Code version -> the finished runs (``table/row/seedN`` of their source) that ran it, over a table's rows."""
    out: dict[str, list[str]] = {}
    for rr in rows:
        for r in rr.runs:
            name = f"{'/'.join(rr.source or (rr.row.id,))}/seed{r.seed}"
            if r.status == "done" and name not in out.get(r.code, ()):
                out.setdefault(r.code, []).append(name)
    return {k: tuple(v) for k, v in sorted(out.items())}


def check_versions(spec: TableSpec, versions: Mapping[str, Sequence[str]], allow_mixed: bool) -> None:
    """Refuse a table mixing code versions (runs whose version was not recorded count as their own version)."""
    if len(versions) > 1 and not allow_mixed:
        listed = "; ".join(f"{v}: {', '.join(runs)}" for v, runs in versions.items())
        raise MixedVersionsError(f"table {spec.id}: its runs come from {len(versions)} code versions ({listed}); "
                                 "rerun them from one version, or pass allow_mixed_versions=true")  # fmt: skip


def claim_samples(rows: Sequence[RowResult], keys: set[str]) -> dict[str, list[dict[str, Sample]]]:
    """Row id -> one ``key -> Sample`` mapping per finished seed (the input of :func:`samenav.tables.stats.judge`)."""
    return {rr.row.id: [{k: r.sample(k) for k in keys if k in r.metrics} for r in rr.runs if r.status == "done"]
            for rr in rows if not rr.row.paper_only}  # fmt: skip


def collect_table(
    spec: TableSpec, runs_root: Path, profile: str, seeds: Sequence[int], recorded: Recorded | None = None,
    allow_mixed_versions: bool = False,
) -> TableResult:
    """Read every row's runs for ``seeds`` (run folders, else ``recorded``), refuse mixed code versions (unless
    allowed), and judge the claims on our means, with intervals, and on the paper's numbers."""
    rows = []
    for row in spec.rows:
        src = source(spec, row)
        runs = () if src is None else tuple(find_run(runs_root, profile, src, s, recorded) for s in seeds)
        rows.append(RowResult(row, _row_status(row, runs), src, runs, _cells(spec, row, runs)))
    versions = code_versions(rows)
    check_versions(spec, versions, allow_mixed_versions)
    ranked = tuple(r.id for r in spec.rows if not r.paper_only)
    ours = {rr.row.id: {c.key: c.mean for c in rr.cells} for rr in rows}
    paper = {rr.row.id: {c.key: (None if c.paper is None else float(c.paper)) for c in rr.cells} for rr in rows}
    samples = claim_samples(rows, {k for c in spec.claims for k in c.keys})
    return TableResult(
        spec,
        profile,
        tuple(seeds),
        tuple(rows),
        tuple(check_claims(spec.claims, ours, ranked)),
        tuple(check_claims(spec.claims, paper, ranked)),
        tuple(judge(c, samples, ranked) for c in spec.claims),
        versions,
    )
