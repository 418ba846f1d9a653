"""One training run: compose-time config -> data, model, trainer, loggers -> fit -> final evaluation -> metrics.json.

``train(cfg)`` is what ``python -m samenav.train`` calls (and what tests and ``samenav.tables`` call in-process).
Errors in the user's input (``SamenavRunError``) are raised before anything is written: data, features, model
config, checkpoint compatibility, schedule, the run folder (writable, not in use, not a finished run unless
``overwrite=true``). While it runs, the run holds the folder's lock (:mod:`samenav.train.lock`). A run that fails
while training (divergence, a crash, SIGTERM, Ctrl-C) records that in ``metrics.json`` without dropping numbers an
earlier attempt wrote there, and keeps its last good checkpoint. docs/runs.md describes the whole life cycle.
"""

from __future__ import annotations

import logging
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from samenav.atomic import write_atomically
from samenav.data.datamodule import NavDataModule
from samenav.errors import EXIT_SIGTERM, ConfigError, RunFolderError, RunTerminated, SamenavRunError
from samenav.report import write_run_report
from samenav.train.callbacks import check_checkpoint_order
from samenav.train.checkpoints import (
    CKPT_DIR,
    AtomicCheckpointIO,
    check_compatible,
    load_checkpoint_file,
    policy_state,
    remove_orphans,
    resolve_ckpt_path,
)
from samenav.train.compute import configure as configure_compute
from samenav.train.evaluate import evaluate_policy
from samenav.train.lock import RunLock, claim_run_logs, drop_run_logs, log_to_run_files
from samenav.train.module import NavLightningModule
from samenav.train.results import RUN_KEY, atomic_write_json, mark_failed, provenance, read_metrics, write_metrics
from samenav.train.schedule import check_optimization
from samenav.train.typecheck import mistyped
from samenav.world.source import ProceduralWorld

log = logging.getLogger(__name__)

METRICS_FILE = "metrics.json"
HYDRA_DIR = ".hydra"  # what Hydra names it (hydra.output_subdir)


# -- building blocks (shared with samenav.eval) ------------------------------------------------------------------
def run_record(cfg: DictConfig) -> dict[str, Any]:
    """What ``metrics.json`` says about the run besides its numbers."""
    overrides: list[str] = []
    try:
        from hydra.core.hydra_config import HydraConfig

        overrides = list(HydraConfig.get().overrides.task)
    except (ValueError, AttributeError):
        pass
    return {
        "task_name": str(cfg.get("task_name", "train")),
        "seed": int(cfg.seed),
        "profile": cfg.get("profile_name"),
        "overrides": overrides,
        "output_dir": str(cfg.paths.output_dir),
    }


def instantiate_checked(node: Any, key: str, check_types: bool = False, **kwargs: Any) -> Any:
    """``hydra.utils.instantiate`` whose failures surface as the samenav error the constructor raised, or as a
    ``ConfigError`` naming the config key (Hydra wraps them in ``InstantiationException``). ``check_types`` first
    checks the node's scalars against the constructor's type hints, for constructors that store a value of the
    wrong type without complaint (Lightning's Trainer takes ``max_steps=3.5``)."""
    from hydra.errors import InstantiationException

    if check_types and (wrong := mistyped(node, key)):
        raise ConfigError(wrong)
    try:
        return instantiate(node, **kwargs)
    except InstantiationException as err:
        cause = err.__cause__
        if isinstance(cause, SamenavRunError):
            raise cause from None
        if isinstance(cause, ImportError):  # an optional package (pyproject.toml's extras), not a broken install
            first = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
            raise ConfigError(f"{key}: {first} -- it is optional: logger=tensorboard|many need "
                              f"pip install -e \".[tensorboard]\"") from None
        if isinstance(cause, (TypeError, ValueError)) and (wrong := mistyped(node, key)):
            raise ConfigError(wrong) from None
        raise ConfigError(f"{key}: {cause if cause is not None else err}") from None


def build_datamodule(cfg: DictConfig) -> NavDataModule:
    """The datamodule from ``cfg.data`` (its constructor validates task names, ratios, splits, batching), given the
    procedural world as its data source (generated on first use, houses rebuilt for the continuous tasks)."""
    dm = instantiate_checked(cfg.data, "data", _convert_="all", world=ProceduralWorld())
    if not isinstance(dm, NavDataModule):
        raise ConfigError(f"data._target_ must build a NavDataModule, got {type(dm).__name__}")
    return dm


def _feature_dim(store: Any) -> int:
    dim = store.feature_dim
    return int(dim() if callable(dim) else dim)


def check_features(dm: NavDataModule, model_cfg: Mapping[str, Any]) -> None:
    """The model's image projection must match the feature files of the data folder."""
    want = model_cfg.get("img_feat_dim")
    try:
        have = _feature_dim(dm.resources.views)
    except (OSError, ValueError, KeyError) as err:
        from samenav.errors import DataNotFoundError

        raise DataNotFoundError(f"view features {dm.layout.path('view_features')}: {err}") from None
    if want is not None and int(want) != have:
        raise ConfigError(f"model.img_feat_dim={want} but the view features in {dm.layout.path('view_features')} "
                          f"have {have} columns; set model.img_feat_dim={have}")


def check_view_features(dm: NavDataModule, eval_splits: list[str]) -> None:
    """Every viewpoint an episode of this run can reach (its start's connected component in the scan graph: the
    training and validation episodes, and those of the final evaluation) has a view-feature entry. Otherwise
    the first episode that walks there fails, possibly hours in (the first validation of ``full`` is at step
    1000); here it fails before the first step, with the keys."""
    from collections import defaultdict

    import numpy as np

    from samenav.errors import DataNotFoundError

    episodes = [ep for eps in dm.train_episodes.values() for ep in eps]
    episodes += [ep for _, _, eps in dm.val_sets for ep in eps]
    episodes += [ep for task in dm.eval_tasks for split in eval_splits
                 for ep in dm.episodes(task, split, required=False)]  # fmt: skip
    starts: dict[str, set[str]] = defaultdict(set)
    for ep in episodes:
        starts[ep.scan].add(ep.start_vp)
    store = dm.resources.views
    keys = set(store.file.keys())
    missing: list[str] = []
    for scan, vps in sorted(starts.items()):
        graph = dm.resources.graphs[scan]
        reach = np.zeros(len(graph.viewpoints), dtype=bool)
        for vp in vps:
            reach |= np.isfinite(graph.dist[graph.idx(vp)])
        missing += [f"{scan}_{graph.viewpoints[i]}" for i in np.flatnonzero(reach)
                    if f"{scan}_{graph.viewpoints[i]}" not in keys]  # fmt: skip
    if missing:
        more = f" ... (+{len(missing) - 5} more)" if len(missing) > 5 else ""
        raise DataNotFoundError(f"view features {store.path}: no entry for {len(missing)} viewpoint(s) that "
                                f"episodes can reach: {', '.join(missing[:5])}{more}")


def build_module(cfg: DictConfig) -> NavLightningModule:
    try:
        return NavLightningModule(
            model=cfg.model,
            moe=cfg.get("moe"),
            algo=cfg.algo,
            optim=cfg.optim,
            lr_schedule=cfg.get("lr_schedule"),
            tasks=cfg.task,
            seed=int(cfg.seed),
            init_from=cfg.get("init_from"),
            init_source=str(cfg.get("init_source", "auto")),
        )
    except (TypeError, ValueError) as err:  # unknown or inconsistent model / moe / algo keys
        raise ConfigError(f"model/moe/algo config: {err}") from None


def _instantiate_all(node: Any, key: str) -> list[Any]:
    if not node:
        return []
    return [instantiate_checked(v, f"{key}.{name}") for name, v in node.items()
            if isinstance(v, Mapping) and "_target_" in v]  # fmt: skip


def write_running(path: Path, run: Mapping[str, Any]) -> None:
    """Mark the run as running, keeping any metrics an earlier attempt wrote."""
    old: dict[str, Any] = {}
    if path.is_file():
        try:
            old = read_metrics(path)
        except (OSError, ValueError):
            old = {}
    atomic_write_json(path, {**{k: v for k, v in old.items() if k != RUN_KEY}, RUN_KEY: {**run, "status": "running"}})


def resolved_config(cfg: DictConfig) -> dict[str, Any]:
    """The run's config as plain data, without Hydra's own node (which holds unresolvable sweep keys)."""
    return {str(k): OmegaConf.to_container(v, resolve=True) if OmegaConf.is_config(v) else cfg[k]  # resolved too
            for k, v in cfg.items_ex(resolve=False) if k != "hydra"}  # fmt: skip


def set_compute(cfg: DictConfig) -> None:
    """``torch_threads`` (small models on an oversubscribed CPU run far faster single-threaded) and
    ``matmul_precision`` (:mod:`samenav.train.compute`)."""
    configure_compute(cfg.get("torch_threads"), str(cfg.get("matmul_precision", "highest")))


def run_dir_given(cfg: DictConfig) -> bool:
    """Whether the user named this run's folder: ``hydra.run.dir`` (``hydra.sweep.dir`` under ``-m``) or
    ``paths.output_dir`` on the command line, or an in-process caller (``compose_config``) that always does."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hc = HydraConfig.get()
    except (ValueError, ImportError):
        return True
    if hc.mode is None:  # composed without a command line: the caller set the folder
        return True
    keys = {"hydra.sweep.dir"} if hc.mode == RunMode.MULTIRUN else {"hydra.run.dir"}
    given = [o.split("=", 1)[0].lstrip("+~") for o in [*hc.overrides.hydra, *hc.overrides.task]]
    return bool((keys | {"paths.output_dir"}) & set(given))


def check_writable(out: Path, subfolders: Sequence[str] = (CKPT_DIR,)) -> None:
    """The run folder and its ``subfolders`` take files (a probe written and removed), or one line saying which
    does not: a run that cannot save would otherwise train (or evaluate) for hours and keep nothing."""
    import tempfile

    for folder in (out, *(out / name for name in subfolders)):
        try:
            made = not folder.exists()
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder):
                pass
            if made and folder != out:  # no empty checkpoints/ for a run that writes none (fast_dev_run)
                folder.rmdir()
        except OSError as err:
            raise RunFolderError(f"run folder {out}: cannot write into {folder} ({err.strerror or err}); "
                                 "choose another with hydra.run.dir=...") from None


def previous_run(out: Path) -> tuple[str | None, bool]:
    """(status recorded in ``metrics.json`` or None, whether ``checkpoints/last.ckpt`` exists)."""
    status = None
    if (out / METRICS_FILE).is_file():
        try:
            status = str(read_metrics(out / METRICS_FILE).get(RUN_KEY, {}).get("status", "unknown"))
        except (OSError, ValueError):
            status = "unreadable"
    return status, (out / CKPT_DIR / "last.ckpt").is_file()


def check_relaunch(out: Path, resuming: bool, overwrite: bool) -> None:
    """A fresh start (no checkpoint to resume) must not overwrite a finished run or bury a resumable one."""
    if resuming or overwrite:
        return
    status, has_last = previous_run(out)
    if status == "done":
        raise RunFolderError(f"run folder {out} holds a finished run (metrics.json status done); extend it with "
                             "ckpt_path=last and a larger trainer.max_steps, or pass overwrite=true to replace it")
    if has_last:
        raise RunFolderError(f"run folder {out} holds {CKPT_DIR}/last.ckpt of an unfinished run (status {status}); "
                             "resume it with ckpt_path=last, or pass overwrite=true to start over")


def clear_previous(out: Path, products: Sequence[str] = ()) -> None:
    """``overwrite=true``: remove the previous run's checkpoints, CSV log and results (and ``products``, the files
    only this kind of run writes, e.g. pretraining's ``policy.pt``) before the new run writes."""
    for name in (CKPT_DIR, "csv"):
        shutil.rmtree(out / name, ignore_errors=True)
    for name in (METRICS_FILE, *products):
        (out / name).unlink(missing_ok=True)


def write_hydra_files(out: Path, cfg: DictConfig) -> None:
    """``.hydra/config.yaml``, ``hydra.yaml`` and ``overrides.yaml``, as Hydra writes them into a run folder: here,
    once the run may use the folder (``conf/hydra/default.yaml`` stops Hydra writing them before samenav's checks,
    into a folder that may then be refused). In-process runs (``compose_config``) get them too."""
    import copy

    from hydra.core.hydra_config import HydraConfig

    try:
        hydra_cfg = HydraConfig.get()
    except ValueError:  # no Hydra config at all (a hand-made DictConfig): nothing to record
        return
    task_cfg = copy.deepcopy(cfg)
    with open_dict(task_cfg):
        task_cfg.pop("hydra", None)
    files = {"config.yaml": task_cfg, "hydra.yaml": OmegaConf.create({"hydra": hydra_cfg}),
             "overrides.yaml": hydra_cfg.overrides.task}  # fmt: skip
    for name, node in files.items():
        text = OmegaConf.to_yaml(node)
        write_atomically(out / HYDRA_DIR / name, lambda f, text=text: f.write(text.encode()))


def require_cuda(key: str, value: str) -> None:
    """``trainer=gpu|ddp`` / ``device=cuda`` on a machine where torch sees no CUDA device: one line that says why
    and what to do, before anything is written (Lightning's own "No supported gpu backend found!" names no fix)."""
    if value.split(":")[0] in ("gpu", "cuda") and not torch.cuda.is_available():
        build = f"built for CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
        raise ConfigError(f"{key}={value} but torch sees no CUDA device (torch {torch.__version__}, {build}): use "
                          "trainer=cpu / device=cpu here, or install the torch build for your CUDA first (README)")


def eval_device(cfg: DictConfig) -> torch.device:
    accel = str(OmegaConf.select(cfg, "trainer.accelerator", default="cpu"))
    return torch.device("cuda" if accel in ("gpu", "cuda", "auto") and torch.cuda.is_available() else "cpu")


# -- the run -----------------------------------------------------------------------------------------------------
def train(cfg: DictConfig) -> dict[str, Any]:
    """Train (and evaluate) as configured; returns what ``metrics.json`` holds (``{}`` on non-zero DDP ranks)."""
    started = time.time()
    out = Path(cfg.paths.output_dir)
    run = run_record(cfg)
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    set_compute(cfg)

    # everything that can be wrong with the input fails here, before a file is written
    dm = build_datamodule(cfg)
    dm.ensure_data()
    check_features(dm, cfg.model)
    dm.setup("fit")  # the data check and every episode file, read now rather than inside fit
    check_view_features(dm, list(cfg.eval_splits) if cfg.get("evaluate", True) else [])
    module = build_module(cfg)
    ckpt = resolve_ckpt_path(cfg.get("ckpt_path"), out, run_dir_given(cfg))
    trainer = build_trainer(cfg, module, ckpt)
    if ckpt is not None:
        run["resumed_from"] = str(ckpt)
    return run_in_folder(cfg, trainer, module, dm, ckpt, run, started,
                         lambda train_time: _after_fit(cfg, trainer, module, dm, ckpt, run, started, train_time))


def build_trainer(cfg: DictConfig, module: L.LightningModule, ckpt: Path | None) -> L.Trainer:
    """The checkpoint to resume checked against ``module``, then the callbacks, loggers and trainer (with the atomic
    checkpoint writer), and the optimizer and schedule against the trainer: what training and pretraining build
    before they touch their run folder, so a mistake in any of it fails first."""
    if ckpt is not None:
        saved = load_checkpoint_file(ckpt)
        check_compatible(saved["state_dict"], module.state_dict(), ckpt,
                         saved_hparams=saved.get("hyper_parameters"), current_hparams=dict(module.hparams))  # fmt: skip
    callbacks = _instantiate_all(cfg.get("callbacks"), "callbacks")
    try:
        check_checkpoint_order(callbacks)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    loggers = _instantiate_all(cfg.get("logger"), "logger")
    require_cuda("trainer.accelerator", str(cfg.trainer.get("accelerator", "auto")))
    trainer: L.Trainer = instantiate_checked(cfg.trainer, "trainer", check_types=True, callbacks=callbacks,
                                             logger=loggers or False, plugins=_plugins(cfg))  # fmt: skip
    try:
        check_optimization(cfg.optim, cfg.get("lr_schedule"), trainer)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return trainer


def _plugins(cfg: DictConfig) -> list[Any]:
    """``trainer.plugins`` plus the atomic checkpoint writer (unless the config brings its own CheckpointIO)."""
    from lightning.pytorch.plugins.io import CheckpointIO

    extra = list(instantiate_checked(cfg.trainer.plugins, "trainer.plugins") or []) \
        if OmegaConf.select(cfg, "trainer.plugins") else []  # fmt: skip
    return extra if any(isinstance(p, CheckpointIO) for p in extra) else [*extra, AtomicCheckpointIO()]


# -- the run's life in its folder (training and pretraining) -----------------------------------------------------
def run_in_folder(cfg: DictConfig, trainer: L.Trainer, module: L.LightningModule, datamodule: L.LightningDataModule,
                  ckpt: Path | None, run: dict[str, Any], started: float, finish: Callable[[float], dict[str, Any]],
                  products: Sequence[str] = ()) -> dict[str, Any]:  # fmt: skip
    """Fit ``module`` in the run folder ``cfg.paths.output_dir``, holding the folder from its checks to the end.

    The one life cycle of ``samenav.train`` and ``samenav.pretrain`` (docs/runs.md): the folder's lock (a second
    run is refused with the holder's pid), then the refusals (a finished run, or an unfinished one with
    ``last.ckpt``, unless resuming or ``overwrite=true``, which first removes the old results and ``products``) and
    the writability probe, all before the first byte is written; then the run's log, ``.hydra/``, ``config.json``
    and the ``run`` record of ``metrics.json`` with its provenance (status ``running``); a fit that fails records
    ``failed`` (with the error) or ``interrupted`` there, keeping an earlier attempt's numbers. ``finish(train
    time)`` does the rest (evaluation, ``policy.pt``) while the folder is still held, and returns the result.
    On DDP ranks other than 0 only the fit (and ``finish``) run."""
    out = Path(cfg.paths.output_dir)
    lock = RunLock(out) if trainer.is_global_zero else None
    if lock is not None:
        lock.acquire()
    try:
        if lock is not None:
            _claim(cfg, out, lock, ckpt, run, products)
        train_time = fit_recorded(trainer, module, datamodule, ckpt, run, out / METRICS_FILE, started)
        return finish(train_time)
    finally:
        if lock is not None:
            lock.release()


def _claim(cfg: DictConfig, out: Path, lock: RunLock, ckpt: Path | None, run: dict[str, Any],
           products: Sequence[str]) -> None:  # fmt: skip
    """The folder checks, then the run's first writes (see :func:`run_in_folder`)."""
    overwrite = bool(cfg.get("overwrite", False))
    check_relaunch(out, resuming=ckpt is not None, overwrite=overwrite)
    check_writable(out)
    if ckpt is None and overwrite:
        clear_previous(out, products)
    remove_orphans(out, out / CKPT_DIR)
    lock.record_pid()
    claim_run_logs()
    write_hydra_files(out, cfg)
    atomic_write_json(out / "config.json", resolved_config(cfg))
    # code version, config + hash, seed, budget kind, machine (samenav.train.results.provenance)
    run.update(provenance(resolved_config(cfg), int(cfg.seed), OmegaConf.select(cfg, "trainer.max_time")))
    write_running(out / METRICS_FILE, run)


def fit_recorded(trainer: L.Trainer, module: L.LightningModule, datamodule: L.LightningDataModule,
                 ckpt: Path | None, run: Mapping[str, Any], metrics_path: Path, started: float) -> float:  # fmt: skip
    """``trainer.fit`` (resuming ``ckpt``); a failure is recorded in ``metrics_path`` and raised again, SIGTERM
    as ``interrupted``. Returns the training time in seconds."""
    t0 = time.perf_counter()
    try:
        with _ranks_get_sigterm(trainer) as sigterm:
            try:
                trainer.fit(module, datamodule=datamodule, ckpt_path=str(ckpt) if ckpt else None)
            except Exception as err:  # a spawned rank's RunTerminated reaches this process as torch's report of it
                if sigterm or RunTerminated.__name__ in str(err):
                    raise RunTerminated(f"terminated (SIGTERM): {str(err).strip().splitlines()[-1]}") from None
                raise
        if trainer.interrupted:
            raise KeyboardInterrupt
    except BaseException as err:
        if trainer.is_global_zero:
            step = trainer.global_step or _final_step(trainer, metrics_path.parent)
            info = {**run, "wall_time_s": time.time() - started, "global_step": step}
            if isinstance(err, KeyboardInterrupt | SystemExit | RunTerminated):  # SIGTERM: Lightning's SIGTERMException
                mark_failed(metrics_path, info, "interrupted")                  # (one process) or RunTerminated
                _set_status(metrics_path, "interrupted")
            else:
                mark_failed(metrics_path, info, f"{type(err).__name__}: {err}")
        raise
    return time.perf_counter() - t0


@contextmanager
def _ranks_get_sigterm(trainer: L.Trainer) -> Iterator[list[int]]:
    """In the main process of ``ddp_spawn`` (which runs no rank, so Lightning handles no signal there): SIGTERM is
    passed on to the ranks, which stop together at a resumable point (``LastCheckpoint``), instead of ending this
    process at once and the ranks with it (torch kills spawned ranks whose parent dies) before they save."""
    from lightning.pytorch.strategies.launchers import _MultiProcessingLauncher

    launcher = trainer.strategy.launcher
    received: list[int] = []
    if not isinstance(launcher, _MultiProcessingLauncher) or threading.current_thread() is not threading.main_thread():
        yield received
        return

    def forward(signum: int, frame: Any) -> None:
        received.append(signum)
        launcher.kill(signum)

    previous = signal.signal(signal.SIGTERM, forward)
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, previous)


def _after_fit(cfg: DictConfig, trainer: L.Trainer, module: NavLightningModule, dm: NavDataModule, ckpt: Path | None,
               run: dict[str, Any], started: float, train_time: float) -> dict[str, Any]:  # fmt: skip
    """Training's ``finish``: the final evaluation of the best checkpoint, ``metrics.json`` done, the report."""
    out = Path(cfg.paths.output_dir)
    metrics_path = out / METRICS_FILE
    start_step = 0
    if not trainer.is_global_zero:
        return {}
    if ckpt is not None:
        start_step = int(load_checkpoint_file(ckpt).get("global_step", 0))
    global_step = _final_step(trainer, out)
    steps = global_step - start_step
    run.update({
        "global_step": global_step,
        "train_time_s": train_time,
        "train_it_per_s": steps / train_time if train_time > 0 else None,
        "batch_size": int(cfg.data.batch_size) * int(trainer.world_size),
    })  # fmt: skip

    metrics: dict[str, float] = {}
    if cfg.get("evaluate", True):
        best = _best_checkpoint(trainer)
        if best is not None:
            module.policy.load_state_dict(policy_state(load_checkpoint_file(best)["state_dict"]))
        run["eval_checkpoint"] = str(best) if best is not None else "final weights"
        limit = int(cfg.eval_batch_size) if trainer.fast_dev_run else cfg.get("eval_max_episodes")
        timings: dict[str, float] = {}
        eval_start = time.perf_counter()
        metrics = evaluate_policy(
            module.policy.to(eval_device(cfg)), dm, splits=list(cfg.eval_splits), batch_size=int(cfg.eval_batch_size),
            task_cfg=cfg.task, out_dir=out, timings=timings, max_episodes=limit,
        )  # fmt: skip
        run["eval_episodes_per_s"] = timings
        run["eval_time_s"] = time.perf_counter() - eval_start
    run.update({"status": "done", "wall_time_s": time.time() - started})
    write_metrics(metrics_path, metrics, run)
    log.info("metrics written to %s", metrics_path)
    write_run_report(out, bool(cfg.get("report", True)))  # report/index.html: curves, metrics, routing, paths
    return read_metrics(metrics_path)


def _final_step(trainer: L.Trainer, out: Path) -> int:
    """The trainer's step; under ddp_spawn the main process never ran a step, so read the final last.ckpt."""
    last = out / "checkpoints" / "last.ckpt"
    if trainer.global_step == 0 and last.is_file():
        return int(load_checkpoint_file(last).get("global_step", 0))
    return int(trainer.global_step)


def _best_checkpoint(trainer: L.Trainer) -> Path | None:
    cb = trainer.checkpoint_callback
    for callback in trainer.checkpoint_callbacks:
        if getattr(callback, "monitor", None):
            cb = callback
    path = getattr(cb, "best_model_path", "") if cb is not None else ""
    return Path(path) if path and Path(path).is_file() else None


def _set_status(path: Path, status: str) -> None:
    data = read_metrics(path)
    data[RUN_KEY]["status"] = status
    atomic_write_json(path, data)


def run_command(body: Callable[[DictConfig], Any], cfg: DictConfig) -> int:
    """A command's body run with the project's exit codes (docs/runs.md): 0 done, 2 user error, 3 divergence,
    143 SIGTERM (``last.ckpt`` saved; resume with ``ckpt_path=last``); each error as one message."""
    from lightning.pytorch.utilities.exceptions import SIGTERMException

    try:
        body(cfg)
    except RunTerminated:  # data parallel: every rank saved last.ckpt at the step they agreed on
        return _terminated(cfg)
    except SamenavRunError as err:
        drop_run_logs()  # stopped before claiming its folder: a refused run leaves that folder's log as it was
        log_to_run_files(log, str(err))
        print(f"error: {err}", file=sys.stderr)
        return err.exit_code
    except SIGTERMException:  # a SystemExit without a code, which would exit 0
        return _terminated(cfg)
    return 0


def _terminated(cfg: DictConfig) -> int:
    msg = f"terminated (SIGTERM); resume with ckpt_path=last hydra.run.dir={cfg.paths.output_dir}"
    log_to_run_files(log, msg)
    print(f"error: {msg}", file=sys.stderr)
    return EXIT_SIGTERM


def main(cfg: DictConfig) -> int:
    """``python -m samenav.train``'s body: :func:`train` under :func:`run_command`."""
    return run_command(train, cfg)


__all__ = ["HYDRA_DIR", "METRICS_FILE", "build_datamodule", "build_module", "build_trainer", "check_features",
           "fit_recorded", "main", "run_command", "run_in_folder", "run_record", "train", "write_hydra_files"]
