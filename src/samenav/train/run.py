"""One training run: compose-time config -> data, model, trainer, loggers -> fit -> final evaluation -> metrics.json.

``train(cfg)`` is what ``python -m samenav.train`` calls (and what tests and ``samenav.tables`` call in-process).
Errors in the user's input (``SamenavRunError``) are raised before anything is written; a run that fails while
training (non-finite loss, a crash, Ctrl-C) records that in ``metrics.json`` without dropping numbers an earlier
attempt wrote there, and keeps its last good checkpoint.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from samenav.data.datamodule import NavDataModule
from samenav.train.checkpoints import check_compatible, load_checkpoint_file, policy_state, resolve_ckpt_path
from samenav.train.compute import configure as configure_compute
from samenav.train.errors import ConfigError, SamenavRunError
from samenav.train.evaluate import evaluate_policy
from samenav.train.module import NavLightningModule, schedule_factor, timer_of
from samenav.train.results import RUN_KEY, atomic_write_json, mark_failed, read_metrics, write_metrics

log = logging.getLogger(__name__)

METRICS_FILE = "metrics.json"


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


def instantiate_checked(node: Any, key: str, **kwargs: Any) -> Any:
    """``hydra.utils.instantiate`` whose failures surface as the samenav error the constructor raised, or as a
    ``ConfigError`` naming the config key (Hydra wraps them in ``InstantiationException``)."""
    from hydra.errors import InstantiationException

    try:
        return instantiate(node, **kwargs)
    except InstantiationException as err:
        cause = err.__cause__
        if isinstance(cause, SamenavRunError):
            raise cause from None
        raise ConfigError(f"{key}: {cause if cause is not None else err}") from None


def build_datamodule(cfg: DictConfig) -> NavDataModule:
    """The datamodule from ``cfg.data`` (its constructor validates task names, ratios, splits, batching)."""
    dm = instantiate_checked(cfg.data, "data", _convert_="all")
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
        from samenav.train.errors import DataNotFoundError

        raise DataNotFoundError(f"view features {dm.layout.path('view_features')}: {err}") from None
    if want is not None and int(want) != have:
        raise ConfigError(f"model.img_feat_dim={want} but the view features in {dm.layout.path('view_features')} "
                          f"have {have} columns; set model.img_feat_dim={have}")


def build_module(cfg: DictConfig) -> NavLightningModule:
    try:
        return NavLightningModule(
            model=cfg.model,
            moe=cfg.get("moe"),
            algo=cfg.algo,
            optim=cfg.optim,
            tasks=cfg.task,
            seed=int(cfg.seed),
            init_from=cfg.get("init_from"),
            init_source=str(cfg.get("init_source", "samenav")),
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
    return {str(k): OmegaConf.to_container(v, resolve=True) if OmegaConf.is_config(v) else v
            for k, v in cfg.items_ex(resolve=False) if k != "hydra"}  # fmt: skip


def set_compute(cfg: DictConfig) -> None:
    """``torch_threads`` (small models on an oversubscribed CPU run far faster single-threaded) and
    ``matmul_precision`` (:mod:`samenav.train.compute`)."""
    configure_compute(cfg.get("torch_threads"), str(cfg.get("matmul_precision", "highest")))


def eval_device(cfg: DictConfig) -> torch.device:
    accel = str(OmegaConf.select(cfg, "trainer.accelerator", default="cpu"))
    return torch.device("cuda" if accel in ("gpu", "cuda", "auto") and torch.cuda.is_available() else "cpu")


# -- the run -----------------------------------------------------------------------------------------------------
def train(cfg: DictConfig) -> dict[str, Any]:
    """Train (and evaluate) as configured; returns what ``metrics.json`` holds (``{}`` on non-zero DDP ranks)."""
    started = time.time()
    out = Path(cfg.paths.output_dir)
    metrics_path = out / METRICS_FILE
    run = run_record(cfg)
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    set_compute(cfg)

    # everything that can be wrong with the input fails here, before a file is written
    dm = build_datamodule(cfg)
    dm.ensure_data()
    check_features(dm, cfg.model)
    module = build_module(cfg)
    ckpt = resolve_ckpt_path(cfg.get("ckpt_path"), out)
    if ckpt is not None:
        saved = load_checkpoint_file(ckpt)
        check_compatible(saved["state_dict"], module.state_dict(), ckpt,
                         saved_hparams=saved.get("hyper_parameters"), current_hparams=dict(module.hparams))  # fmt: skip
        run["resumed_from"] = str(ckpt)
    callbacks = _instantiate_all(cfg.get("callbacks"), "callbacks")
    loggers = _instantiate_all(cfg.get("logger"), "logger")
    trainer: L.Trainer = instantiate_checked(cfg.trainer, "trainer", callbacks=callbacks, logger=loggers or False)
    try:
        schedule_factor(cfg.optim.get("schedule"), max_steps=trainer.max_steps, timer=timer_of(trainer))
    except ValueError as err:
        raise ConfigError(str(err)) from None

    if trainer.is_global_zero:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(out / "config.json", resolved_config(cfg))
        write_running(metrics_path, run)
    start_step = 0
    t0 = time.perf_counter()
    try:
        trainer.fit(module, datamodule=dm, ckpt_path=str(ckpt) if ckpt else None)
        if trainer.interrupted:
            raise KeyboardInterrupt
    except BaseException as err:
        if trainer.is_global_zero:
            info = {**run, "wall_time_s": time.time() - started, "global_step": trainer.global_step}
            if isinstance(err, KeyboardInterrupt | SystemExit):
                mark_failed(metrics_path, info, "interrupted")
                _set_status(metrics_path, "interrupted")
            else:
                mark_failed(metrics_path, info, f"{type(err).__name__}: {err}")
        raise
    train_time = time.perf_counter() - t0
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
        metrics = evaluate_policy(
            module.policy.to(eval_device(cfg)), dm, splits=list(cfg.eval_splits), batch_size=int(cfg.eval_batch_size),
            task_cfg=cfg.task, out_dir=out, timings=timings, max_episodes=limit,
        )  # fmt: skip
        run["eval_episodes_per_s"] = timings
    run.update({"status": "done", "wall_time_s": time.time() - started})
    write_metrics(metrics_path, metrics, run)
    log.info("metrics written to %s", metrics_path)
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


def main(cfg: DictConfig) -> int:
    """CLI body: run, turning user errors into one message and their exit code."""
    try:
        train(cfg)
    except SamenavRunError as err:
        log.error("%s", err)
        import sys

        print(f"error: {err}", file=sys.stderr)
        return err.exit_code
    return 0


__all__ = ["METRICS_FILE", "build_datamodule", "build_module", "check_features", "main", "run_record", "train"]
