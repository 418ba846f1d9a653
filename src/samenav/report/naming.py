"""How a run is named, grouped and tagged in wandb / CSV / TensorBoard, so a lab can find it again.

The rule (one home, used by the config resolvers below and by ``samenav.tables.reproduce``):

* name: ``<experiment>/<row>/s<seed>`` (``moe_routing/token/s0``); ``<experiment>/s<seed>`` for an experiment's
  reference run without a row; ``<task_name>/s<seed>`` for a plain run (``train/s0``, ``eval/s0``);
* group: the table or experiment (``moe_routing``), else the task name (``train``);
* tags: ``profile:<profile>`` and ``data:<task mixture>`` (the ``data`` config chosen, e.g. ``seven_tasks``).

The experiment and row are Hydra's choices for ``+experiment=...`` and ``+experiment/rows/<experiment>=...`` (what a
``-m +experiment=<table>`` sweep sets); ``reproduce`` names its rows explicitly (``run_name=...``), since it passes a
row as plain overrides. Any of ``run_name`` / ``run_group`` / ``run_tags`` can be overridden on the command line.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

ROWS_GROUP = "experiment/rows/{experiment}"


def run_name(task_name: str, seed: int, experiment: str | None = None, row: str | None = None) -> str:
    """The rule above: ``moe_routing/token/s0``, ``moe_routing/s0`` or ``train/s0``."""
    parts = [experiment] if experiment else [task_name]
    if experiment and row:
        parts.append(row)
    return "/".join([*parts, f"s{int(seed)}"])


def run_group(task_name: str, experiment: str | None = None) -> str:
    return experiment or task_name


def run_tags(profile: str | None, mixture: str | None) -> list[str]:
    return [f"profile:{profile or 'none'}", f"data:{mixture or 'none'}"]


def hydra_choices() -> Mapping[str, Any]:
    """Hydra's config-group choices of the running job ({} outside a Hydra job: a plain name then)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return {}
    return dict(HydraConfig.get().runtime.choices)


def experiment_and_row(choices: Mapping[str, Any]) -> tuple[str | None, str | None]:
    experiment = choices.get("experiment")
    if not experiment:
        return None, None
    row = choices.get(ROWS_GROUP.format(experiment=experiment))
    return str(experiment), (str(row) if row else None)


def _name_resolver(task_name: str, seed: Any) -> str:
    return run_name(str(task_name), int(seed), *experiment_and_row(hydra_choices()))


def _group_resolver(task_name: str) -> str:
    return run_group(str(task_name), experiment_and_row(hydra_choices())[0])


def _tags_resolver(profile: Any = None) -> list[str]:
    choices = hydra_choices()
    return run_tags(None if profile is None else str(profile), choices.get("data"))


def register() -> None:
    """``${samenav.run_name:${task_name},${seed}}``, ``${samenav.run_group:${task_name}}``,
    ``${samenav.run_tags:${profile_name}}`` (registered by ``samenav.train.config.register_resolvers``)."""
    from omegaconf import OmegaConf

    for key, fn in (("samenav.run_name", _name_resolver), ("samenav.run_group", _group_resolver),
                    ("samenav.run_tags", _tags_resolver)):  # fmt: skip
        if not OmegaConf.has_resolver(key):
            OmegaConf.register_new_resolver(key, fn)


__all__ = ["register", "run_group", "run_name", "run_tags"]
