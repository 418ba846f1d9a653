"""The one way to build the policy, and the ``model`` / ``moe`` config nodes it is built from.

:func:`build_policy` takes what each caller has — a preset name (``conf/model/<name>.yaml``: tests, benchmarks),
the trainer's composed ``cfg.model`` / ``cfg.moe`` nodes, or the plain mappings a checkpoint saved — so training,
evaluation, pretraining, conversion and the parameter counts all construct the same ``SAMEPolicy`` the same way.
``python -m samenav.models.params`` and ``python -m samenav.convert`` take the trainer's override syntax
(``model=small moe/position=ffn moe/routing=token moe.num_experts=16 model.hidden_size=256``) through
:func:`compose_config`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig, OmegaConf

from samenav import CONF_DIR
from samenav.tasks import register_resolvers

from .moe import MoEConfig

if TYPE_CHECKING:
    from .policy import SAMEPolicy


def model_presets() -> list[str]:
    """The ``model=<name>`` choices: the files of ``conf/model``."""
    return sorted(p.stem for p in (CONF_DIR / "model").glob("*.yaml"))


def load_model_config(name: str) -> DictConfig:
    """The ``conf/model/<name>.yaml`` node; an unknown name lists the presets."""
    path = CONF_DIR / "model" / f"{name}.yaml"
    if not path.exists():
        raise ValueError(f"unknown model config {name!r}; valid choices: {', '.join(model_presets())}")
    node = OmegaConf.load(path)
    assert isinstance(node, DictConfig)
    return node


def _plain(node: Any) -> Any:
    """Resolved plain containers: a DictConfig node's interpolations resolved, a mapping copied."""
    if OmegaConf.is_config(node):
        register_resolvers()  # ${samenav.num_tasks:} in conf/model
        return OmegaConf.to_container(node, resolve=True)
    return dict(node) if isinstance(node, Mapping) else node


def build_policy(model: str | Mapping[str, Any] = "tiny", moe: MoEConfig | Mapping[str, Any] | None = None,
                 **overrides: Any) -> SAMEPolicy:  # fmt: skip
    """The ``SAMEPolicy`` of a ``model`` config — a preset name or a node / mapping with ``_target_`` and sizes —
    with the ``moe`` node (``None``: dense) and keyword overrides of model keys (``img_feat_dim=16``,
    ``text_init=None``).

    An impossible value (``moe.top_k`` > ``moe.num_experts``, an unknown routing) raises the constructor's own
    ValueError / TypeError rather than Hydra's wrapper, so every command reports it in one line."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    cfg = dict(_plain(load_model_config(model) if isinstance(model, str) else model))
    if "_target_" not in cfg:
        raise ValueError(f"model config needs a _target_ (e.g. samenav.models.policy.SAMEPolicy); keys: {sorted(cfg)}")
    cfg.update(overrides)
    moe_node = asdict(moe) if isinstance(moe, MoEConfig) else _plain(moe)
    try:
        return instantiate(cfg, moe=moe_node, _convert_="all")
    except InstantiationException as err:
        if isinstance(err.__cause__, TypeError | ValueError):
            raise err.__cause__ from None
        raise


def split_model_override(overrides: Sequence[str], default: str) -> tuple[str, list[str]]:
    """``model=<name>`` picks ``conf/model/<name>.yaml``; the other overrides are returned unchanged."""
    model, rest = default, []
    for item in overrides:
        if item.startswith("model="):
            model = item.removeprefix("model=")
        else:
            rest.append(item)
    if model not in model_presets():
        raise ValueError(f"unknown model config {model!r}; valid choices: {', '.join(model_presets())}")
    return model, rest


def compose_config(model: str, overrides: Sequence[str] = ()) -> DictConfig:
    """``{model: conf/model/<model>.yaml, moe: conf/moe/default.yaml}`` with Hydra ``overrides`` applied."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose(config_name=None, overrides=[f"+model={model}", "+moe=default", *overrides])


__all__ = ["build_policy", "compose_config", "load_model_config", "model_presets", "split_model_override"]
