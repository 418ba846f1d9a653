"""Bring Hydra multirun outputs (``python -m samenav.train -m +experiment=<table> ...``, e.g. through
``hydra/launcher=submitit_slurm``) into the tables' run layout, so ``reproduce collect_only=true`` renders them.

A job is matched to a table row by what the rows vary — the experiment, then the MoE, algorithm, task mixture,
batching and initialisation keys of its saved ``.hydra/config.yaml`` — against the same keys of each run row of
that experiment, composed with the job's profile. Infrastructure overrides (logger, trainer, paths, launcher) do not
matter. The job's small result files are copied (checkpoints are not) to
``<runs_dir>/<profile>/<source table>/<source row>/seed<N>/``; a finished run already there is kept.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf

from samenav.tables.collect import METRICS_FILE, RUN_FILE, read_run, run_dir
from samenav.tables.spec import TableSpec, source

# What the paper's tables vary between rows (dotted keys of the training config).
ROW_KEYS = ("moe", "algo", "data.train_tasks", "data.val_tasks", "data.batching", "init_from", "model.text_init")
_CHECKPOINT = "checkpoint"  # any init_from: `init: pretrained` rows start from one
_COPY = (METRICS_FILE, "config.json", "routing_eval.json", "routing_val.json", "routing_train.json", ".hydra")


def row_signature(cfg: DictConfig) -> str:
    """The row-defining part of a training config, as canonical YAML."""
    picked = {k: OmegaConf.to_container(v) if OmegaConf.is_config(v := OmegaConf.select(cfg, k)) else v
              for k in ROW_KEYS}  # fmt: skip
    if picked.get("init_from") is not None:  # a start from a checkpoint (which one, the run's own record says)
        picked["init_from"] = _CHECKPOINT
    return yaml.safe_dump(json.loads(json.dumps(picked, default=str)), sort_keys=True)


def row_signatures(specs: Mapping[str, TableSpec], experiment: str, profile: str) -> list[tuple[str, tuple[str, str]]]:
    """(signature, source row) of every row of the tables that use ``experiment``; reused rows give their source."""
    from samenav.train.config import compose_config

    out = []
    for spec in specs.values():
        if spec.experiment != experiment:
            continue
        for row in spec.rows:
            src = source(spec, row)
            if src is None:
                continue
            src_spec = specs[src[0]]
            src_row = src_spec.row(src[1])
            start = [f"init_from={_CHECKPOINT}"] if src_row.init == "pretrained" else []  # the sweep passes its own
            overrides = [f"profile={profile}", f"+experiment={src_spec.experiment}", *src_row.overrides, *start]
            out.append((row_signature(compose_config("train", overrides)), src))
    return out


def _experiment(overrides: list[str]) -> str | None:
    for o in overrides:
        key, _, value = o.lstrip("+~").partition("=")
        if key == "experiment":
            return value
    return None


def import_multirun(
    src: Path, specs: Mapping[str, TableSpec], runs_root: Path, log: Callable[[str], None] = print
) -> list[Path]:
    """Copy every finished job under ``src`` into the run layout; returns the run folders written."""
    signatures: dict[tuple[str, str], list[tuple[str, tuple[str, str]]]] = {}
    written = []
    for metrics in sorted(Path(src).rglob(METRICS_FILE)):
        job = metrics.parent
        hydra_dir = job / ".hydra"
        if not (hydra_dir / "config.yaml").is_file() or not (hydra_dir / "overrides.yaml").is_file():
            log(f"import: {job}: no .hydra/config.yaml + overrides.yaml, not a Hydra job folder; skipped")
            continue
        if read_run(job, 0).status != "done":
            log(f"import: {job}: not a finished run; skipped")
            continue
        overrides = yaml.safe_load((hydra_dir / "overrides.yaml").read_text()) or []
        cfg = OmegaConf.load(hydra_dir / "config.yaml")
        experiment, profile, seed = _experiment(overrides), str(cfg.get("profile_name")), int(cfg.get("seed", 0))
        if experiment is None:
            log(f"import: {job}: no +experiment=... in its overrides; skipped")
            continue
        if (experiment, profile) not in signatures:
            signatures[(experiment, profile)] = row_signatures(specs, experiment, profile)
        sig = row_signature(cfg)
        matches = sorted({src for s, src in signatures[(experiment, profile)] if s == sig})
        if len(matches) != 1:
            log(f"import: {job}: matches {len(matches)} rows of {experiment} ({matches}); skipped")
            continue
        dest = run_dir(runs_root, profile, *matches[0], seed)
        if read_run(dest, seed).status == "done":
            log(f"import: {job}: {dest} already has a finished run; kept")
            continue
        dest.mkdir(parents=True, exist_ok=True)
        for name in _COPY:
            if (job / name).is_dir():
                shutil.copytree(job / name, dest / name, dirs_exist_ok=True)
            elif (job / name).is_file():
                shutil.copy2(job / name, dest / name)
        record: dict[str, Any] = {"status": "done", "imported_from": str(job), "overrides": overrides}
        (dest / RUN_FILE).write_text(json.dumps(record, indent=1) + "\n")
        log(f"import: {job} -> {dest}")
        written.append(dest)
    return written
