"""``python -m samenav.eval ckpt=PATH`` — evaluate a checkpoint on every task and split.

Writes ``submissions/submit_{task}_{split}.json`` (the standard format, scored by ``python -m samenav.score``) and
``metrics.json`` (``split/task/metric`` -> number, plus a ``run`` record) into the run folder.
``python -m samenav.eval policy=random profile=quick`` evaluates the uniformly random control policy instead.

``ckpt`` is a training checkpoint (``.ckpt``) or a samenav policy file (what ``python -m samenav.convert`` writes
from DUET / ScaleVLN / SAME weights). The model is rebuilt from the checkpoint's own ``model`` / ``moe`` config
(``use_ckpt_config=false``: from this command's ``model`` / ``moe`` instead, which must then match its tensors).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from samenav.cli import hydra_command
from samenav.errors import ConfigError
from samenav.train.config import register_resolvers

log = logging.getLogger(__name__)
register_resolvers()

POLICIES = ("checkpoint", "random")


def load_policy_from_checkpoint(cfg: DictConfig) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The policy of ``cfg.ckpt`` (weights checked against the configuration first) and the checkpoint's config."""
    from samenav.models.config import build_policy
    from samenav.models.weights import CHECKPOINT_FORMAT
    from samenav.train.checkpoints import check_compatible, load_checkpoint_file, policy_state

    if not cfg.get("ckpt"):
        raise ConfigError("policy=checkpoint needs ckpt=PATH (a .ckpt written by python -m samenav.train); "
                          "or use policy=random")
    ckpt = load_checkpoint_file(cfg.ckpt)
    converted = ckpt.get("format") == CHECKPOINT_FORMAT  # samenav.convert: unprefixed tensors, config under "config"
    saved = dict((ckpt.get("config") if converted else ckpt.get("hyper_parameters")) or {})
    if cfg.use_ckpt_config and "model" in saved:
        model_cfg, moe_cfg = saved["model"], saved.get("moe")
    else:
        model_cfg = OmegaConf.to_container(cfg.model, resolve=True)
        moe_cfg = OmegaConf.to_container(cfg.moe, resolve=True) if cfg.get("moe") is not None else None
    try:
        policy = build_policy(model_cfg, moe_cfg)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"model/moe config: {err}") from None
    state = dict(ckpt["state_dict"]) if converted else policy_state(ckpt["state_dict"])
    current = {"model": model_cfg, "moe": moe_cfg}
    check_compatible(state, policy.state_dict(), cfg.ckpt, saved_hparams=saved, current_hparams=current)
    policy.load_state_dict(state)
    return policy, {"model": model_cfg, "moe": moe_cfg, "global_step": ckpt.get("global_step")}


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate as configured; returns what ``metrics.json`` holds."""
    from samenav.train.evaluate import evaluate_policy
    from samenav.train.lock import claim_run_logs
    from samenav.train.results import read_metrics, write_metrics
    from samenav.train.run import (
        METRICS_FILE,
        build_datamodule,
        check_features,
        check_writable,
        require_cuda,
        run_record,
        set_compute,
        write_hydra_files,
    )

    started = time.time()
    if cfg.policy not in POLICIES:
        raise ConfigError(f"policy must be one of {', '.join(POLICIES)}, got {cfg.policy!r}")
    require_cuda("device", str(cfg.get("device", "auto")))  # before the data is read or anything written
    out = Path(cfg.paths.output_dir)
    torch.manual_seed(int(cfg.seed))
    set_compute(cfg)
    np.random.seed(int(cfg.seed))
    dm = build_datamodule(cfg)
    dm.ensure_data()
    run = run_record(cfg)
    policy = None
    if cfg.policy == "checkpoint":
        policy, info = load_policy_from_checkpoint(cfg)
        check_features(dm, info["model"])
        run.update({"ckpt": str(cfg.ckpt), "ckpt_global_step": info["global_step"]})
        device = cfg.get("device", "auto")
        device = ("cuda" if torch.cuda.is_available() else "cpu") if device == "auto" else device
        policy = policy.to(torch.device(device))
    run["policy"] = str(cfg.policy)
    check_writable(out, ("submissions",))  # before the evaluation, not after it
    claim_run_logs()
    write_hydra_files(out, cfg)
    timings: dict[str, float] = {}
    metrics = evaluate_policy(policy, dm, splits=list(cfg.splits), batch_size=int(cfg.batch_size), task_cfg=cfg.task,
                              out_dir=out, timings=timings, max_episodes=cfg.get("max_episodes"),
                              seed=int(cfg.seed))  # fmt: skip
    run.update({"status": "done", "wall_time_s": time.time() - started, "eval_episodes_per_s": timings})
    path = write_metrics(out / METRICS_FILE, metrics, run)
    log.info("metrics written to %s", path)
    from samenav.report import write_run_report
    from samenav.train.run import resolved_config

    write_run_report(out, bool(cfg.get("report", True)), config=resolved_config(cfg))  # report/index.html
    return read_metrics(path)


def main(cfg: DictConfig) -> int:
    """``python -m samenav.eval``'s body: :func:`evaluate` with training's exit codes (docs/runs.md)."""
    from samenav.train.run import run_command

    return run_command(evaluate, cfg)


if __name__ == "__main__":
    hydra_command("eval", main)()
