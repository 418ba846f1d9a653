"""``python -m samenav.tables.reproduce profile=smoke|quick|full [seeds=[0,1]] [tables=[balance]] ...``

Runs what is missing for the paper's tables, then writes every table. Resumable: a (row, seed) whose
``experiments/runs/<profile>/<table>/<row>/seed<N>/metrics.json`` is finished is reused, so a killed sweep
continues where it stopped. Run folders are not committed; the tables are. A (row, seed) without a run folder is
trained, but while it is not, the tables keep the numbers ``experiments/results/<profile>/<table>.json`` already
records for it (``collect_only=true`` on a fresh checkout re-renders the committed tables; nothing measured is
dropped). Each missing run is one training job::

    python -m samenav.train profile=P seed=S +experiment=<table's experiment> <row overrides> hydra.run.dir=<run dir>

launched as a subprocess (``launcher=subprocess``, the default: a crash or leak stays inside its job) or, for
short profiles, in this process (``launcher=inprocess``: one Hydra compose + training call per run, saving the
interpreter and torch import per row). A failed job does not stop the others: its row is rendered as failed with
the reason (the tail of its stderr), and the exit status is 1.

A run that was killed after writing ``checkpoints/last.ckpt`` continues from it (``ckpt_path=last``).

Rows whose spec says ``init: pretrained`` start from the VLN-pretrained checkpoint of the profile
(``init_from=<policy.pt>``), resolved when the sweep starts: the cached run of ``python -m samenav.pretrain
profile=quick`` for ``quick`` (``profile=smoke cache=true`` for ``smoke``), pretrained in this process first if it is
not there yet; ``full`` takes the cached ``profile=full cache=true`` run but never pretrains at paper size here (make it
on GPUs, or give ``pretrained=<policy.pt>``). Each run's ``run.json`` records the checkpoint and its pretraining
config key, and the tables name them.

On a cluster, ``hydra_launcher=submitit_slurm`` (the optional ``slurm`` extra) sends each job through that Hydra
launcher as a one-job multirun (``python -m samenav.train -m ... hydra.sweeper.params=null hydra.sweep.dir=<run
dir>``); ``jobs=N`` keeps N of them queued at once and launcher settings go in ``train_overrides``
(``train_overrides=[logger=csv,trainer=gpu,hydra.launcher.partition=gpu]``).

Jobs already run as Hydra multiruns (``python -m samenav.train -m +experiment=<table> ...``) are brought into that
layout with ``import_from=<multirun dir>`` (matched to rows by their configs, see ``samenav.tables.imports``).

Options (``key=value``): profile, seeds, tables, only (run only these sources, ``only=[moe_routing/same]``; the
tables still show every row), jobs (parallel subprocesses), timeout_s, force (rerun finished runs), dry_run (print
the plan), collect_only (render from what exists), launcher, train_overrides (appended to every training command;
default ``[logger=csv]``, e.g. ``train_overrides=[logger=csv,trainer=gpu]``), train_module (default samenav.train),
specs_dir, runs_dir, results_dir, import_from, allow_mixed_versions (a table refuses runs from different code
versions unless this is true; it then names them: exit status 2 and nothing written otherwise), pretrained (the
checkpoint ``init: pretrained`` rows start from, instead of the profile's pretraining), pretrain_overrides (appended
to the profile's pretraining overrides, e.g. ``pretrain_overrides=[trainer=ddp]``; they change its config key).
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import IO, Any

from samenav.tables import figures
from samenav.tables.collect import (
    RUN_FILE,
    MixedVersionsError,
    TableResult,
    collect_table,
    read_run,
    recorded_runs,
    run_dir,
)
from samenav.tables.render import format_duration, to_json_text, to_latex, to_markdown
from samenav.tables.spec import Row, TableSpec, load_specs, source
from samenav.train.results import code_version as results_code_version
from samenav.train.results import version_label

ROOT = Path(__file__).resolve().parents[3]  # the checkout (editable install); paths default to it
# Seeds and per-job time limit of each profile (the profile config itself, conf/profile/<name>.yaml, sizes the run).
PROFILE_DEFAULTS: dict[str, dict[str, Any]] = {
    "smoke": {"seeds": (0,), "timeout_s": 1800.0, "launcher": "subprocess"},
    "quick": {"seeds": (0, 1, 2), "timeout_s": 4 * 3600.0, "launcher": "subprocess"},
    "full": {"seeds": (0,), "timeout_s": None, "launcher": "subprocess"},
}
STDOUT_LOG = "reproduce.stdout.log"
STDERR_LOG = "reproduce.stderr.log"
_TAIL_LINES = 25
LAST_CKPT = Path("checkpoints") / "last.ckpt"  # where the trainer keeps the checkpoint `ckpt_path=last` resumes
# The pretraining run whose cached checkpoint a profile's `init: pretrained` rows start from, and whether a sweep
# may pretrain it in this process when it is missing (the paper-size one is made on GPUs, never here).
PRETRAIN_PROFILES: dict[str, tuple[tuple[str, ...], bool]] = {
    "smoke": (("profile=smoke", "cache=true"), True),
    "quick": (("profile=quick",), True),
    "full": (("profile=full", "cache=true"), False),
}


class BadInput(SystemExit):
    """Input that cannot make a table (one line on stderr, exit status 2, nothing written)."""

    def __init__(self, message: str) -> None:
        print(message, file=sys.stderr)
        super().__init__(2)


@dataclass(frozen=True)
class Options:
    """Command-line options of ``reproduce`` (see the module docstring)."""

    profile: str = "smoke"
    seeds: tuple[int, ...] = ()
    tables: tuple[str, ...] = ()
    only: tuple[str, ...] = ()
    jobs: int = 1
    timeout_s: float | None = None
    force: bool = False
    dry_run: bool = False
    collect_only: bool = False
    allow_mixed_versions: bool = False  # let a table hold runs from different code versions (it then names them)
    launcher: str = ""
    hydra_launcher: str = ""  # e.g. submitit_slurm: each job becomes a one-job multirun through that launcher
    train_overrides: tuple[str, ...] = ("logger=csv",)  # metrics.json holds the results; no wandb folder per row
    train_module: str = "samenav.train"
    specs_dir: Path = ROOT / "experiments" / "specs"
    runs_dir: Path = ROOT / "experiments" / "runs"
    results_dir: Path = ROOT / "experiments" / "results"
    import_from: Path | None = None
    pretrained: Path | None = None  # the checkpoint `init: pretrained` rows start from (default: the profile's)
    pretrain_overrides: tuple[str, ...] = ()  # appended to the profile's pretraining overrides


_LISTS = ("seeds", "tables", "only", "train_overrides", "pretrain_overrides")
_BOOLS = ("force", "dry_run", "collect_only", "allow_mixed_versions")


def split_list(text: str) -> list[str]:
    """``[a,b=[1,2],c]`` -> ``["a", "b=[1,2]", "c"]``: commas split only outside brackets, so Hydra overrides with
    list values pass through ``train_overrides`` unchanged. A bare value is a one-element list."""
    text = text.strip()
    if text.startswith("[") and text.endswith("]"):
        text = text[1:-1]
    items, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch in "[{(") - (ch in "]})")
        if ch == "," and depth == 0:
            items.append(cur.strip())
            cur = ""
        else:
            cur += ch
    items.append(cur.strip())
    return [i for i in items if i]


def _value(key: str, text: str) -> Any:
    try:
        if key in _LISTS:
            items = split_list(text)
            return tuple(int(x) for x in items) if key == "seeds" else tuple(items)
        if key in _BOOLS:
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError("expected true or false")
            return text.lower() in ("true", "1")
        if key == "jobs":
            return int(text)
        if key == "timeout_s":
            return None if text.lower() in ("null", "none", "") else float(text)
        if key.endswith("_dir") or key in ("import_from", "pretrained"):
            return Path(text)
    except ValueError as e:
        raise SystemExit(f"reproduce: {key}={text!r}: {e}") from e
    return text


def parse_options(argv: Sequence[str]) -> Options:
    """``key=value`` arguments (lists as ``seeds=[0,1]``; see the module docstring) -> :class:`Options`."""
    known = [f.name for f in fields(Options)]
    cli: dict[str, str] = {}
    for arg in argv:
        key, eq, text = arg.partition("=")
        if not eq:
            raise SystemExit(f"reproduce: expected key=value, got {arg!r}; options: {', '.join(known)}")
        cli[key.strip()] = text
    unknown = sorted(set(cli) - set(known))
    if unknown:
        raise SystemExit(f"reproduce: unknown option(s) {unknown}; valid: {', '.join(known)}")
    profile = cli.get("profile", "smoke")
    defaults = PROFILE_DEFAULTS.get(profile, {"seeds": (0,), "timeout_s": None, "launcher": "subprocess"})
    values: dict[str, Any] = {"profile": profile, **defaults}
    values.update({k: _value(k, v) for k, v in cli.items()})
    opts = Options(**values)
    if opts.launcher not in ("subprocess", "inprocess"):
        raise SystemExit(f"reproduce: launcher must be 'subprocess' or 'inprocess', got {opts.launcher!r}")
    if opts.launcher == "inprocess" and opts.jobs != 1:
        raise SystemExit("reproduce: launcher=inprocess runs one job at a time; use launcher=subprocess with jobs>1")
    if opts.hydra_launcher and opts.launcher != "subprocess":
        raise SystemExit("reproduce: hydra_launcher=... submits jobs from subprocesses; use launcher=subprocess")
    if not opts.seeds:
        raise SystemExit("reproduce: seeds is empty")
    return opts


@dataclass(frozen=True)
class PretrainedInit:
    """The checkpoint ``init: pretrained`` rows start from: ``overrides`` of its cached pretraining run (None when
    given as ``pretrained=<file>``), whether this process may make it, and what the run records."""

    path: Path
    overrides: tuple[str, ...] | None
    make: bool

    @property
    def key(self) -> str | None:
        """``<profile>-<config key>`` of the pretraining run (its cache folder's name, or its ``pretrain.json``)."""
        if self.overrides is not None:
            return self.path.parent.name
        summary = self.path.parent / "pretrain.json"
        try:
            data = json.loads(summary.read_text())
            return f"{data.get('profile') or 'custom'}-{data['key']}"
        except (OSError, ValueError, KeyError, TypeError):
            return None

    @property
    def command(self) -> str | None:
        """The command that makes (or found made) the checkpoint."""
        return None if self.overrides is None else shlex.join(["python", "-m", "samenav.pretrain", *self.overrides])

    def record(self) -> dict[str, Any]:
        """What a row's ``run.json`` records (the checkpoint relative to the checkout where it lies inside it)."""
        shown = self.path.relative_to(ROOT) if self.path.is_relative_to(ROOT) else self.path
        return {"mode": "pretrained", "checkpoint": str(shown), "key": self.key, "pretrain": self.command}


def pretrained_init(opts: Options) -> PretrainedInit:
    """Where the profile's pretrained checkpoint is (composing its pretraining config; nothing is trained here)."""
    if opts.pretrained is not None:
        return PretrainedInit(opts.pretrained.expanduser().resolve(), None, False)
    if opts.profile not in PRETRAIN_PROFILES:
        raise SystemExit(f"reproduce: profile {opts.profile!r} has no pretraining for its `init: pretrained` rows; "
                         f"give pretrained=<policy.pt> (profiles with one: {', '.join(PRETRAIN_PROFILES)})")
    from samenav.errors import SamenavRunError
    from samenav.pretrain.run import pretrained_checkpoint

    base, make = PRETRAIN_PROFILES[opts.profile]
    overrides = (*base, *opts.pretrain_overrides)
    from samenav.cli import describe_override_error, is_config_error

    try:
        return PretrainedInit(pretrained_checkpoint(overrides).resolve(), overrides, make)
    except SamenavRunError as err:
        raise SystemExit(f"reproduce: pretrain_overrides={list(opts.pretrain_overrides)}: {err}") from None
    except Exception as err:  # an override Hydra cannot apply: one line naming it
        if not is_config_error(err):
            raise
        raise SystemExit(f"reproduce: pretrain_overrides={list(opts.pretrain_overrides)}: "
                         f"{describe_override_error(err, overrides)}") from None


def check_train_overrides(todo: Sequence[Job], opts: Options) -> None:
    """The first job's training config composes (its overrides carry ``train_overrides``): a bad override stops the
    sweep here with one line, instead of failing every job."""
    if not todo or opts.hydra_launcher or opts.train_module != "samenav.train":
        return
    from samenav.cli import describe_override_error, is_config_error
    from samenav.train.config import compose_config

    overrides = [o for o in todo[0].overrides if not o.startswith("hydra.run.dir=")]
    try:
        compose_config("train", overrides)
    except Exception as err:
        if not is_config_error(err):
            raise
        try:  # a row's own bad override fails that row's job, not the sweep: blame train_overrides only if it is theirs
            compose_config("train", [o for o in overrides if o not in opts.train_overrides])
        except Exception as row_err:
            if not is_config_error(row_err):
                raise
            return
        raise SystemExit(f"reproduce: train_overrides={list(opts.train_overrides)}: "
                         f"{describe_override_error(err, overrides)}") from None


def ensure_init(init: PretrainedInit, log: Callable[[str], None] = print) -> None:
    """Make the pretrained checkpoint if this profile may and it is missing; a missing one that may not be made,
    or a pretraining that fails on its input, stops the sweep before any row is trained (exit status 2)."""
    if init.path.is_file():
        return
    if not init.make:
        how = (f"make it with `{init.command}` (on GPUs, e.g. with trainer=ddp in pretrain_overrides) or "
               if init.command else "")  # fmt: skip
        raise BadInput(f"reproduce: the pretrained checkpoint {init.path} does not exist; {how}give "
                       "pretrained=<policy.pt> (a pretraining run's or a converted ScaleVLN checkpoint)")  # fmt: skip
    from samenav.errors import SamenavRunError
    from samenav.pretrain.run import ensure_pretrained

    assert init.overrides is not None
    log(f"reproduce: pretraining the initialisation of the `init: pretrained` rows: {init.command}")
    try:
        ensure_pretrained(list(init.overrides))
    except SamenavRunError as err:
        raise BadInput(f"reproduce: pretraining ({init.command}) failed: {err}") from None


@dataclass(frozen=True)
class Job:
    """One training run: a (table, row) source at one seed."""

    spec: TableSpec
    row: Row
    seed: int
    path: Path
    overrides: tuple[str, ...]  # everything after `python -m samenav.train [-m]`
    module: str = "samenav.train"
    multirun: bool = False
    init: Mapping[str, Any] = field(default_factory=lambda: {"mode": "none"})  # what the run's weights start from

    @property
    def name(self) -> str:
        return f"{self.spec.id}/{self.row.id}/seed{self.seed}"

    @property
    def command(self) -> list[str]:
        return [sys.executable, "-m", self.module, *(["-m"] if self.multirun else []), *self.overrides]


def row_overrides(spec: TableSpec, row: Row, profile: str, seed: int, extra: Sequence[str] = (),
                  init_from: Path | None = None) -> list[str]:  # fmt: skip
    """The training overrides of a run row (without ``hydra.run.dir``), its loggers' run named after the row;
    ``init_from``: the checkpoint an ``init: pretrained`` row starts from (:func:`plan` passes the sweep's)."""
    from samenav.report.naming import run_name

    if init_from is not None and row.init != "pretrained":
        raise ValueError(f"{spec.id}/{row.id} is `init: {row.init}`: it takes no init_from")
    init = [f"init_from={init_from}"] if init_from is not None else []
    names = [f"run_name={run_name('train', seed, spec.id, row.id)}", f"run_group={spec.id}"]
    return [f"profile={profile}", f"seed={seed}", f"+experiment={spec.experiment}", *row.overrides, *init, *names,
            *extra]  # fmt: skip


def output_overrides(path: Path, hydra_launcher: str = "") -> tuple[str, ...]:
    """Make the run write into ``path``: a plain run, or a one-job multirun through ``hydra_launcher``.

    The multirun drops the experiment's own sweep (``hydra.sweeper.params=null``), so it is this row only.
    """
    if not hydra_launcher:
        return (f"hydra.run.dir={path}",)
    return ("hydra.sweeper.params=null", f"hydra/launcher={hydra_launcher}", f"hydra.sweep.dir={path}",
            "hydra.sweep.subdir=.")  # fmt: skip


def plan(specs: dict[str, TableSpec], opts: Options, init: PretrainedInit | None = None) -> tuple[list[Job], list[Job]]:
    """(jobs to run, finished jobs reused) for the selected tables, each source trained once per seed; ``init``:
    the checkpoint of the ``init: pretrained`` rows (default: :func:`pretrained_init`, composed when one is planned)."""
    selected = opts.tables or tuple(specs)
    unknown = [t for t in selected if t not in specs]
    if unknown:
        raise SystemExit(f"reproduce: unknown table(s) {unknown}; tables: {', '.join(specs)}")
    sources: list[tuple[str, str]] = []
    for t in selected:
        for row in specs[t].rows:
            src = source(specs[t], row)
            if src is not None and src not in sources:
                sources.append(src)
    if opts.only:
        wanted = [tuple(o.split("/", 1)) for o in opts.only]
        bad = [o for o, w in zip(opts.only, wanted) if w not in sources]
        if bad:
            raise SystemExit(f"reproduce: only={bad} are not run rows of the selected tables; run rows: "
                             + ", ".join("/".join(s) for s in sources))  # fmt: skip
        sources = [s for s in sources if s in wanted]
    todo, done = [], []
    for table, rid in sources:
        spec, row = specs[table], specs[table].row(rid)
        if row.init == "pretrained" and init is None:
            init = pretrained_init(opts)
        start = init if row.init == "pretrained" else None
        for seed in opts.seeds:
            path = run_dir(opts.runs_dir, opts.profile, table, rid, seed).resolve()
            found = read_run(path, seed)
            finished = found.status == "done" or found.refused  # a refused record is kept to inspect: force=true
            resume = ("ckpt_path=last",) if not opts.force and not finished and (path / LAST_CKPT).is_file() else ()
            resume += ("overwrite=true",) if opts.force else ()  # the trainer refuses to replace a run otherwise
            overrides = (*row_overrides(spec, row, opts.profile, seed, opts.train_overrides,
                                        None if start is None else start.path), *resume,
                         *output_overrides(path, opts.hydra_launcher))  # fmt: skip
            job = Job(spec, row, seed, path, overrides, opts.train_module, multirun=bool(opts.hydra_launcher),
                      init=start.record() if start is not None else {"mode": "none"})  # fmt: skip
            (done if finished and not opts.force else todo).append(job)
    return todo, done


def _clean_tail(text: str, lines: int = _TAIL_LINES) -> str:
    """Last lines of a log, with progress-bar carriage returns collapsed to their final state."""
    kept = [ln.rsplit("\r", 1)[-1].rstrip() for ln in text.splitlines()]
    kept = [ln for ln in kept if ln.strip()]
    return "\n".join(kept[-lines:])


def code_version() -> str:
    """The code version the jobs run from (:func:`samenav.train.results.code_version`, as a comparable label)."""
    return version_label(results_code_version())


def _record(job: Job, status: str, started: float, **extra: Any) -> dict[str, Any]:
    return {
        "status": status,
        "table": job.spec.id,
        "row": job.row.id,
        "seed": job.seed,
        "overrides": list(job.overrides),
        "command": shlex.join(job.command),
        "started": datetime.fromtimestamp(started, UTC).isoformat(timespec="seconds"),
        "wall_time_s": round(time.time() - started, 3),
        "host": platform.node(),
        "python": platform.python_version(),
        "code": code_version(),
        "init": dict(job.init),
        **extra,
    }


def _write_record(job: Job, record: dict[str, Any]) -> None:
    job.path.mkdir(parents=True, exist_ok=True)
    tmp = job.path / f".{RUN_FILE}.tmp"
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(job.path / RUN_FILE)


_CHILDREN: set[subprocess.Popen[bytes]] = set()
_CHILDREN_LOCK = threading.Lock()


def _run_child(
    command: list[str], out: IO[str], err: IO[str], env: dict[str, str], timeout_s: float | None
) -> int | None:
    """Run a training process to its end; None when it ran past ``timeout_s`` (then it is killed)."""
    proc = subprocess.Popen(command, stdout=out, stderr=err, env=env)
    with _CHILDREN_LOCK:
        _CHILDREN.add(proc)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None
    except BaseException:  # interrupted while waiting (this thread got the signal): the job ends with us
        _stop([proc])
        raise
    finally:
        with _CHILDREN_LOCK:
            _CHILDREN.discard(proc)


def stop_children() -> None:
    """Terminate the training processes still running (this process is being stopped: they must not outlive it)."""
    with _CHILDREN_LOCK:
        procs = list(_CHILDREN)
    _stop(procs)


def _stop(procs: Sequence[subprocess.Popen[bytes]]) -> None:
    for proc in procs:
        proc.terminate()
    for proc in procs:
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()


def run_subprocess(job: Job, timeout_s: float | None) -> dict[str, Any]:
    """Run one job as ``python -m samenav.train ...``; logs go to the run directory."""
    job.path.mkdir(parents=True, exist_ok=True)
    started = time.time()
    env = dict(os.environ)  # Hydra's short error message, so the table shows the cause, not a traceback
    out_path, err_path = job.path / STDOUT_LOG, job.path / STDERR_LOG
    with out_path.open("w") as out, err_path.open("w") as err:
        rc = _run_child(job.command, out, err, env, timeout_s)
    tail = _clean_tail(err_path.read_text(errors="replace"))
    where = f"log: {err_path}"
    if rc is None:
        return _record(job, "failed", started, rc=None, reason=f"timed out after {timeout_s:.0f} s ({where})\n{tail}")
    if rc != 0:
        return _record(job, "failed", started, rc=rc, reason=f"exit status {rc} ({where})\n{tail}")
    if read_run(job.path, job.seed).status != "done":
        reason = f"exit status 0 but no finished metrics.json ({where})\n{tail}"
        return _record(job, "failed", started, rc=0, reason=reason)
    return _record(job, "done", started, rc=0)


def run_inprocess(job: Job) -> dict[str, Any]:
    """Run one job in this process: compose the config like the CLI would, then call the training function."""
    import traceback

    started = time.time()
    job.path.mkdir(parents=True, exist_ok=True)
    try:
        from samenav.tables.inprocess import train_inprocess

        train_inprocess(job.overrides, job.path)
    except BaseException as e:  # a failing row must not end the sweep
        if isinstance(e, KeyboardInterrupt):
            raise
        tb = _clean_tail(traceback.format_exc())
        (job.path / STDERR_LOG).write_text(traceback.format_exc())
        return _record(job, "failed", started, rc=None, reason=f"{type(e).__name__}: {e}\n{tb}")
    if read_run(job.path, job.seed).status != "done":
        return _record(job, "failed", started, rc=None, reason="training returned but wrote no finished metrics.json")
    return _record(job, "done", started, rc=0)


PROGRESS_EVERY_S = 60.0  # how often a sweep logs its running rows' own progress


def run_jobs(jobs: Sequence[Job], opts: Options, log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Run ``jobs`` (``opts.jobs`` at a time for subprocesses), recording each outcome in its ``run.json``.

    Progress: each row's end says rows done / total and the ETA from the rows done; every ``PROGRESS_EVERY_S``
    seconds a line gives the running rows' own progress (their ``progress.json``, ``samenav.report.progress``)."""
    from samenav.report.progress import SweepProgress

    progress = SweepProgress(len(jobs), opts.jobs if opts.launcher != "inprocess" else 1)

    def one(i_job: tuple[int, Job]) -> dict[str, Any]:
        i, job = i_job
        log(f"[{i + 1}/{len(jobs)}] {job.name}: {shlex.join(job.overrides)}")
        progress.start(job.name, job.path)
        record = run_inprocess(job) if opts.launcher == "inprocess" else run_subprocess(job, opts.timeout_s)
        progress.finish(job.name, record["wall_time_s"])
        _write_record(job, record)
        first = (record.get("reason") or "").splitlines()[:1]
        log(f"[{i + 1}/{len(jobs)}] {job.name}: {record['status']} in {format_duration(record['wall_time_s'])}"
            + (f" — {first[0]}" if first else "") + f"; {progress.summary()}")  # fmt: skip
        return record

    try:
        with progress.heartbeat(log, PROGRESS_EVERY_S):
            if opts.jobs <= 1:
                return [one(x) for x in enumerate(jobs)]
            with ThreadPoolExecutor(max_workers=opts.jobs) as pool:
                try:
                    return list(pool.map(one, enumerate(jobs)))
                except BaseException:
                    pool.shutdown(wait=False, cancel_futures=True)
                    stop_children()  # before leaving the pool, which waits for its threads, which wait for their jobs
                    raise
    except BaseException:  # Ctrl-C / SIGTERM: stop the jobs too; finished runs stay, the rest resumes next time
        stop_children()
        raise


def write_table(table: TableResult, out_dir: Path) -> list[Path]:
    """Markdown, LaTeX, JSON and (where the spec asks) a figure for one table."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sid = table.spec.id
    paths = [out_dir / f"{sid}.md", out_dir / f"{sid}.tex", out_dir / f"{sid}.json"]
    paths[0].write_text(to_markdown(table))
    paths[1].write_text(to_latex(table))
    paths[2].write_text(to_json_text(table))
    fig = figures.table_figure(table, out_dir / f"{sid}.png")
    return paths + ([fig] if fig else [])


def write_routing_figures(
    specs: dict[str, TableSpec], tables: Sequence[str], opts: Options, log: Callable[[str], None] = print
) -> list[Path]:
    """One expert-usage figure per trained row that wrote routing statistics (summed over its seeds)."""
    out = []
    seen: set[tuple[str, str]] = set()
    for t in tables:
        for row in specs[t].rows:
            src = source(specs[t], row)
            if src is None or src in seen:
                continue
            seen.add(src)
            files = [figures.find_routing_stats(run_dir(opts.runs_dir, opts.profile, *src, s)) for s in opts.seeds]
            stats = []
            for f in (f for f in files if f is not None):
                try:
                    stats.append(figures.load_routing_stats(f))
                except ValueError as e:  # a bad file costs its figure, never the tables
                    log(f"reproduce: skipping routing figure input {e}")
            if stats:
                path = opts.results_dir / opts.profile / "routing" / f"{src[0]}__{src[1]}.png"
                title = f"expert usage: {src[0]}/{src[1]}, profile {opts.profile}, {len(stats)} seed(s)"
                out.append(figures.routing_figure(figures.merge_routing_stats(stats), path, title))
    return out


def machine() -> str:
    """The machine the runs were collected on, for the results' README."""
    try:
        torch = version("torch")
    except PackageNotFoundError:
        torch = "not installed"
    cpu = f"{os.cpu_count()} CPU cores"
    return f"`{platform.node()}`, {cpu}, {platform.platform()}, Python {platform.python_version()}, torch {torch}"


def total_run_time(tables: Sequence[TableResult]) -> float:
    """Wall time of every finished run behind these tables, each (source row, seed) counted once."""
    seen: dict[Path, float] = {}
    for t in tables:
        for rr in t.rows:
            for r in rr.runs:
                if r.status == "done" and r.wall_time_s is not None:
                    seen[r.path] = r.wall_time_s
    return math.fsum(seen.values())


def paper_order(specs: Mapping[str, TableSpec]) -> list[str]:
    """Table ids in the paper's order ("Table 1" ... "Table 7"), untitled / supplementary tables last."""

    def number(t: str) -> tuple[int, str]:
        m = re.match(r"Table (\d+)", specs[t].title)
        return (int(m.group(1)) if m else 1000, t)

    return sorted(specs, key=number)


def write_index(
    tables: Sequence[TableResult], opts: Options, elapsed_s: float, path: Path, command: str | None = None
) -> Path:
    """``README.md`` of a profile's results: how they were made, then one line per table (rows, claims, time)."""
    lines = [
        f"# Tables of the SAME paper — profile `{opts.profile}`",
        "",
        f"- command: `{command or 'samenav.tables.reproduce.reproduce(...)'}`",
        f"- seeds: {', '.join(map(str, opts.seeds))}",
        f"- rendered by code `{code_version()}`; the code versions of the runs are in each table's notes (a table "
        "refuses runs of different versions unless allow_mixed_versions=true)",
        f"- machine: {machine()}",
        f"- generated {datetime.now(UTC).isoformat(timespec='seconds')}; this invocation took "
        f"{format_duration(elapsed_s)}; the finished runs behind these tables took "
        f"{format_duration(total_run_time(tables))} (sum of their wall times)",
        "",
        "| table | rows done | failed | not run | claims that hold (95 % interval) | wall time of its runs |",
        "|---|---|---|---|---|---|",
    ]
    for t in tables:
        st = [rr.status for rr in t.rows if rr.status != "paper"]
        held = sum(v.verdict == "holds" for v in t.verdicts)
        done = st.count("done") + st.count("partial")
        written = (path.parent / f"{t.spec.id}.md").exists()  # a table never rendered for this profile: no link
        title = f"[{t.spec.title}]({t.spec.id}.md)" if written else f"{t.spec.title} (not rendered)"
        if len(t.versions) > 1:
            title += f" (runs of {len(t.versions)} code versions)"
        lines.append(
            f"| {title} | {done}/{len(st)} | {st.count('failed')} | {st.count('missing')} | "
            f"{held}/{len(t.claims)} | {format_duration(t.wall_time_s)} |"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


@dataclass
class Summary:
    """What one invocation did."""

    ran: list[dict[str, Any]] = field(default_factory=list)
    reused: int = 0
    tables: list[TableResult] = field(default_factory=list)
    written: list[Path] = field(default_factory=list)

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.ran if r["status"] != "done"]


def reproduce(opts: Options, log: Callable[[str], None] = print, command: str | None = None) -> Summary:
    """Plan, run what is missing, collect and render; see the module docstring."""
    t0 = time.time()
    specs = load_specs(opts.specs_dir)
    if opts.import_from is not None:
        from samenav.tables.imports import import_multirun

        import_multirun(opts.import_from, specs, opts.runs_dir, log)
    out_dir = opts.results_dir / opts.profile
    try:  # read before any training, so a damaged results file stops us before hours of runs, not after
        recorded = recorded_runs(out_dir, specs, opts.runs_dir, opts.profile)
    except ValueError as e:
        raise SystemExit(f"reproduce: {e}") from e
    todo, done = plan(specs, opts)
    check_train_overrides(todo, opts)
    summary = Summary(reused=len(done))
    log(f"reproduce: profile {opts.profile}, seeds {list(opts.seeds)}: {len(todo)} run(s) to do, {len(done)} reused")
    if not opts.collect_only:
        _log_inits(todo, done, log)
    if opts.dry_run:
        for job in todo:
            log(f"  {shlex.join(job.command)}")
        return summary
    if not opts.collect_only and todo:
        start = next((j.init for j in todo if j.init["mode"] == "pretrained"), None)
        if start is not None:  # before any row: a missing checkpoint stops the sweep here, not in every row
            ensure_init(pretrained_init(opts), log)
        summary.ran = run_jobs(todo, opts, log)
    selected = opts.tables or tuple(specs)
    # every table is collected before any is written: a refused table overwrites nothing. Tables not selected are
    # only read for the index's line, so a mix of code versions there refuses nothing (the line says so)
    try:
        collected = {t: collect_table(specs[t], opts.runs_dir, opts.profile, opts.seeds, recorded,
                                      opts.allow_mixed_versions or t not in selected)
                     for t in paper_order(specs)}  # fmt: skip
    except MixedVersionsError as e:
        raise BadInput(f"reproduce: {e}") from e
    kept = {r.path for t in collected.values() for rr in t.rows for r in rr.runs if r.recorded_in}
    if kept:
        log(f"reproduce: {len(kept)} run(s) read from {out_dir}/*.json (their run folders are absent)")
    for t in selected:
        summary.tables.append(collected[t])
        summary.written += write_table(collected[t], out_dir)
    summary.written += write_routing_figures(specs, selected, opts, log)
    # the index lists every table (those not selected this time keep their line, read from the runs on disk)
    index = write_index(list(collected.values()), opts, time.time() - t0, out_dir / "README.md", command)
    summary.written.append(index)
    log(f"reproduce: wrote {len(summary.written)} files under {out_dir} in {format_duration(time.time() - t0)}")
    for f in summary.failed:
        log(f"  FAILED {f['table']}/{f['row']}/seed{f['seed']}: {(f.get('reason') or '').splitlines()[0]}")
    return summary


def _log_inits(todo: Sequence[Job], done: Sequence[Job], log: Callable[[str], None]) -> None:
    """Say which checkpoint the pretrained rows start from, and which reused runs recorded another start."""
    start = next((j.init for j in todo if j.init["mode"] == "pretrained"), None)
    if start is not None:
        there = "found" if Path(start["checkpoint"]).is_file() else "made when the sweep starts"
        log(f"reproduce: `init: pretrained` rows start from {start['checkpoint']} ({start['key']}; {there})")
    for job in done:
        was = read_run(job.path, job.seed).record.get("init")
        if isinstance(was, Mapping) and was.get("checkpoint") != job.init.get("checkpoint"):
            log(f"reproduce: {job.name} is reused but started from {was.get('checkpoint') or 'no checkpoint'}, not "
                f"{job.init.get('checkpoint') or 'no checkpoint'} (force=true reruns it)")  # fmt: skip


def _terminate(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help", "help") for a in argv):
        print(f"usage: python -m samenav.tables.reproduce [KEY=VALUE ...]\n\n{__doc__.strip()}")
        return 0
    command = shlex.join(["python", "-m", "samenav.tables.reproduce", *argv])
    previous = signal.signal(signal.SIGTERM, _terminate)  # a killed sweep stops its training jobs (see run_jobs)
    try:
        summary = reproduce(parse_options(argv), command=command)
    except SystemExit as err:  # a bad option or input file: its one-line message, exit 2 (a signal keeps its code)
        if not isinstance(err.code, str):
            raise
        print(f"error: {err.code}", file=sys.stderr)
        return 2
    except OSError as err:  # e.g. out_dir / runs_dir not writable
        print(f"error: reproduce: {err.filename or ''}: {err.strerror or err}", file=sys.stderr)
        return 2
    finally:  # in-process callers (tests, notebooks) get their own handler back
        signal.signal(signal.SIGTERM, previous)
    return 1 if summary.failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
