"""One pretraining run: config -> pretraining data, model, trainer -> fit -> ``policy.pt`` for fine-tuning.

``pretrain(cfg)`` is what ``python -m samenav.pretrain`` calls. Its product is a samenav policy checkpoint
(``samenav.models.weights.save_policy``, format ``samenav.policy/1``) of the best held-out checkpoint, which
``python -m samenav.train init_from=<run>/policy.pt`` starts from (an MoE configuration upcycles it: every expert
a copy of the dense projection, routers fresh). With ``cache: true`` (the ``quick`` profile) the run folder is
``<paths.data_dir>/pretrained/<profile>-<key>``, ``key`` a hash of everything that decides the weights, and a run
whose ``policy.pt`` is already there returns it without training: every table row that starts from the
pretrained initialisation reuses one checkpoint (as the embedded world is generated once per preset and seed).
User errors (``SamenavRunError``) are raised before anything is written. The run folder lives as a training's
does (:func:`samenav.train.run.run_in_folder`: lock, refusals, ``metrics.json``'s run record with provenance and
status, atomic checkpoints); ``pretrain.json`` is the summary of a finished run.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig, OmegaConf, open_dict

from samenav.errors import ConfigError
from samenav.train.checkpoints import (
    CKPT_DIR,
    LAST,
    load_checkpoint_file,
    policy_state,
    resolve_ckpt_path,
)
from samenav.train.results import atomic_write_json, write_metrics
from samenav.train.run import (
    METRICS_FILE,
    _best_checkpoint,
    _final_step,
    build_trainer,
    check_features,
    instantiate_checked,
    run_command,
    run_dir_given,
    run_in_folder,
    set_compute,
)
from samenav.world.source import ProceduralWorld

log = logging.getLogger(__name__)

POLICY_FILE = "policy.pt"
SUMMARY_FILE = "pretrain.json"
# what decides the pretrained weights (paths, logging and progress settings do not)
_DATA_IGNORED = ("world_dir", "num_workers", "feature_cache_size")
_TRAINER_KEYS = ("max_steps", "devices", "num_nodes", "strategy", "accumulate_grad_batches", "gradient_clip_val",
                 "gradient_clip_algorithm", "val_check_interval", "precision")


def cache_key(cfg: DictConfig) -> str:
    """12 hex digits of the config parts that decide the weights (model, proxy, data, optim, trainer budget, seed)."""
    def plain(key: str) -> Any:
        node = OmegaConf.select(cfg, key)
        return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node

    data = {k: v for k, v in (plain("data") or {}).items() if k not in _DATA_IGNORED}
    trainer = {k: plain(f"trainer.{k}") for k in _TRAINER_KEYS}
    parts = {"model": plain("model"), "proxy": plain("proxy"), "data": data, "optim": _optim_key(plain),
             "trainer": trainer, "seed": plain("seed"), "init_from": plain("init_from")}  # fmt: skip
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:12]


_DEFAULT_TARGETS = {"optim": "torch.optim.AdamW", "lr_schedule": "samenav.train.schedule.schedule_factor"}


def _optim_key(plain: Callable[[str], Any]) -> dict[str, Any]:
    """``optim`` and ``lr_schedule`` in the shape the key had before they were two instantiable nodes
    (``{lr, weight_decay, betas, schedule: {...}}``), so the caches pretrained before stay found; a ``_target_``
    other than AdamW / the step schedule joins the key, since it changes the weights."""
    out: dict[str, Any] = {}
    for key in ("optim", "lr_schedule"):
        node = dict(plain(key) or {})
        node.pop("_partial_", None)
        if node.get("_target_") == _DEFAULT_TARGETS[key]:
            node.pop("_target_")
        if key == "optim":
            out.update(node)
        else:
            out["schedule"] = node
    return out


def cache_dir(cfg: DictConfig) -> Path:
    return Path(cfg.paths.data_dir) / "pretrained" / f"{cfg.get('profile_name') or 'custom'}-{cache_key(cfg)}"


def pretrained_checkpoint(overrides: Sequence[str] = ("profile=quick",)) -> Path:
    """Where the cached pretraining run of ``overrides`` keeps (or will keep) its ``policy.pt``: what a table row's
    ``init_from`` names. ``python -m samenav.pretrain <overrides>`` makes it (or finds it made)."""
    from samenav.pretrain.config import compose_pretrain_config

    cfg = compose_pretrain_config(overrides)
    if not cfg.get("cache"):
        raise ConfigError("pretrained_checkpoint: these overrides do not cache their run (cache=false); give "
                          "`cache=true` or profile=quick")  # fmt: skip
    return cache_dir(cfg) / POLICY_FILE


def ensure_pretrained(overrides: Sequence[str] = ("profile=quick",)) -> Path:
    """The cached ``policy.pt`` of ``overrides``, pretrained in this process first if it is not there yet: what a
    table row that starts from the pretrained initialisation passes as ``init_from``."""
    from samenav.pretrain.config import compose_pretrain_config

    path = pretrained_checkpoint(overrides)
    if not path.is_file():
        pretrain(compose_pretrain_config(overrides, path.parent))
    return path


def build_pretrain_module(cfg: DictConfig, mrc_classes: int | None) -> Any:
    from samenav.pretrain.module import PretrainLightningModule

    try:
        return PretrainLightningModule(model=cfg.model, optim=cfg.optim, lr_schedule=cfg.get("lr_schedule"),
                                       proxy=cfg.proxy, seed=int(cfg.seed),
                                       mrc_classes=mrc_classes, init_from=cfg.get("init_from"),
                                       init_source=str(cfg.get("init_source", "auto")))  # fmt: skip
    except (TypeError, ValueError) as err:
        raise ConfigError(f"model/proxy config: {err}") from None


def _check_dense(cfg: DictConfig) -> None:
    moe = cfg.get("moe")
    if moe is not None and str(moe.get("routing", "none")) != "none":
        raise ConfigError("pretraining trains the dense DUET backbone (moe.routing=none); MoE rows start from its "
                          "checkpoint by upcycling (python -m samenav.train init_from=<run>/policy.pt)")


def _summary(out: Path) -> dict[str, Any]:
    return json.loads((out / SUMMARY_FILE).read_text())


def pretrain(cfg: DictConfig) -> dict[str, Any]:
    """Pretrain as configured; returns what ``pretrain.json`` holds (``{}`` on non-zero DDP ranks)."""
    from samenav.pretrain.data import PretrainDataModule
    from samenav.pretrain.tasks import check_tasks

    started = time.time()
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    set_compute(cfg)
    _check_dense(cfg)
    try:
        tasks = check_tasks(cfg.proxy.tasks or {})
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if bool(cfg.get("cache")):
        with open_dict(cfg):
            cfg.paths.output_dir = str(cache_dir(cfg))
    out = Path(cfg.paths.output_dir)
    if bool(cfg.get("cache")) and (out / POLICY_FILE).is_file() and (out / SUMMARY_FILE).is_file():
        log.info("pretrained checkpoint already made by this configuration: %s", out / POLICY_FILE)
        return _summary(out)

    # everything that can be wrong with the input fails here, before a file is written
    dm = instantiate_checked(cfg.data, "data", _convert_="all", world=ProceduralWorld())
    if not isinstance(dm, PretrainDataModule):
        raise ConfigError(f"data._target_ must build a PretrainDataModule, got {type(dm).__name__}")
    dm.ensure_data()
    check_features(dm, cfg.model)
    dm.setup("fit")  # reads the sources, refuses validation / test houses, sets the held-out episodes aside
    mrc_classes = None
    if "mrc" in tasks:
        store = dm.view_classes
        if store is None:
            raise ConfigError("proxy.tasks has mrc but data.root has no view class targets: set data.mrc_targets="
                              "<per-view class distributions keyed like the view features> or drop mrc")
        mrc_classes = int(store.num_classes)
        if cfg.proxy.get("mrc_obj_mask_rate") is not None and dm.object_classes is None:
            raise ConfigError("proxy.mrc_obj_mask_rate needs per-object class targets: the generated world's own "
                              "(data.root a generated world, data.mrc_targets unset); drop it for views only")
    module = build_pretrain_module(cfg, mrc_classes)
    ckpt_path = cfg.get("ckpt_path")
    if bool(cfg.get("cache")) and ckpt_path is None and (out / CKPT_DIR / f"{LAST}.ckpt").is_file():
        ckpt_path = LAST  # a cached run killed before resumes (exactly) instead of stopping at its unfinished folder
    ckpt = resolve_ckpt_path(ckpt_path, out, bool(cfg.get("cache")) or run_dir_given(cfg))
    trainer = build_trainer(cfg, module, ckpt)

    run: dict[str, Any] = {"task_name": "pretrain", "seed": int(cfg.seed), "profile": cfg.get("profile_name"),
                           "key": cache_key(cfg), "output_dir": str(out), "tasks": tasks,
                           "sources": {t: len(e) for t, e in dm.train_episodes.items()},
                           "heldout": {t: len(e) for _, t, e in dm.val_sets}}  # fmt: skip
    if ckpt is not None:
        run["resumed_from"] = str(ckpt)
    record = dict(run)  # metrics.json's run record: the summary's fields, then provenance and status (train's format)
    return run_in_folder(cfg, trainer, module, dm, ckpt, record, started,
                         lambda train_time: _after_fit(cfg, trainer, module, ckpt, run, record, started, train_time),
                         products=(POLICY_FILE, SUMMARY_FILE))  # fmt: skip


def _after_fit(cfg: DictConfig, trainer: L.Trainer, module: Any, ckpt: Path | None, run: dict[str, Any],
               record: dict[str, Any], started: float, train_time: float) -> dict[str, Any]:  # fmt: skip
    """Pretraining's ``finish``: ``policy.pt`` of the best held-out checkpoint, ``pretrain.json`` (the summary a
    cached run is found by) and ``metrics.json`` done (the held-out numbers beside the run record)."""
    if not trainer.is_global_zero:
        return {}
    out = Path(cfg.paths.output_dir)
    best = _best_checkpoint(trainer)
    if best is not None:
        module.policy.load_state_dict(policy_state(load_checkpoint_file(best)["state_dict"]))
    from samenav.models.weights import save_policy

    save_policy(out / POLICY_FILE, module.policy, OmegaConf.to_container(cfg.model, resolve=True), None)
    start = int(load_checkpoint_file(ckpt).get("global_step", 0)) if ckpt is not None else 0
    global_step = _final_step(trainer, out)  # under ddp_spawn this process never ran a step
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("heldout/")}
    run.update({"status": "done", "global_step": global_step, "train_time_s": train_time,
                "steps_per_s": (global_step - start) / train_time if train_time > 0 else None,
                "policy": str(out / POLICY_FILE), "policy_from": str(best) if best is not None else "final weights",
                "heldout_metrics": metrics, "wall_time_s": time.time() - started})  # fmt: skip
    atomic_write_json(out / SUMMARY_FILE, run)
    write_metrics(out / METRICS_FILE, metrics, {**record, **{k: v for k, v in run.items() if k != "heldout_metrics"}})
    log.info("pretrained policy written to %s", out / POLICY_FILE)
    return run


def main(cfg: DictConfig) -> int:
    """``python -m samenav.pretrain``'s body: :func:`pretrain` with training's exit codes."""
    return run_command(pretrain, cfg)


__all__ = ["POLICY_FILE", "SUMMARY_FILE", "cache_dir", "cache_key", "ensure_pretrained", "main", "pretrain",
           "pretrained_checkpoint"]
