"""Compose the ``model`` and ``moe`` config nodes the way the trainer does, for the model's own commands.

``python -m samenav.models.params`` and ``python -m samenav.convert`` take the trainer's override syntax
(``model=small moe/position=ffn moe/routing=token moe.num_experts=16 model.hidden_size=256``) and build the
policy with ``hydra.utils.instantiate(cfg.model, moe=cfg.moe)``, exactly as training will.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from .policy import CONF_DIR


def split_model_override(overrides: Sequence[str], default: str) -> tuple[str, list[str]]:
    """``model=<name>`` picks ``conf/model/<name>.yaml``; the other overrides are returned unchanged."""
    model, rest = default, []
    for item in overrides:
        if item.startswith("model="):
            model = item.removeprefix("model=")
        else:
            rest.append(item)
    choices = sorted(p.stem for p in (CONF_DIR / "model").glob("*.yaml"))
    if model not in choices:
        raise ValueError(f"unknown model config {model!r}; valid choices: {', '.join(choices)}")
    return model, rest


def compose_config(model: str, overrides: Sequence[str] = ()) -> DictConfig:
    """``{model: conf/model/<model>.yaml, moe: conf/moe/default.yaml}`` with Hydra ``overrides`` applied."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose(config_name=None, overrides=[f"+model={model}", "+moe=default", *overrides])


def instantiate_policy(cfg: DictConfig, **model_overrides: Any) -> Any:
    """The trainer's call: ``instantiate(cfg.model, moe=cfg.moe)``."""
    from hydra.utils import instantiate

    return instantiate(cfg.model, moe=cfg.moe, **model_overrides)


__all__ = ["compose_config", "instantiate_policy", "split_model_override"]
