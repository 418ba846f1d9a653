"""``conf/pretrain.yaml`` and its groups under ``conf/pretrain/``, addressed by their short names.

The training command's ``profile=`` / ``+experiment=`` pick ``conf/profile`` / ``conf/experiment``; pretraining has
its own profiles and experiments under ``conf/pretrain/``, and the same short names select them:
``profile=smoke`` becomes ``pretrain/profile=smoke``, ``+experiment=scalevln`` ``+pretrain/experiment=scalevln``
(every other override passes unchanged). The CLI, tests and tables compose through :func:`expand_overrides`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from samenav.train.config import CONF_DIR, compose_config

GROUP_DIR = CONF_DIR / "pretrain"


def pretrain_groups() -> list[str]:
    return sorted(p.name for p in GROUP_DIR.iterdir() if p.is_dir())


def expand_overrides(overrides: Sequence[str]) -> list[str]:
    """``[+~]group=...`` for a group of ``conf/pretrain/`` -> ``[+~]pretrain/group=...``; others unchanged."""
    groups = set(pretrain_groups())
    out = []
    for item in overrides:
        prefix = item[: len(item) - len(item.lstrip("+~"))]
        key, sep, value = item[len(prefix):].partition("=")
        out.append(f"{prefix}pretrain/{key}{sep}{value}" if key in groups else item)
    return out


def compose_pretrain_config(overrides: Sequence[str] = (), output_dir: str | Path | None = None) -> DictConfig:
    """The config ``python -m samenav.pretrain <overrides>`` runs (``output_dir``: its run folder)."""
    return compose_config("pretrain", expand_overrides(overrides), output_dir)


__all__ = ["GROUP_DIR", "compose_pretrain_config", "expand_overrides", "pretrain_groups"]
