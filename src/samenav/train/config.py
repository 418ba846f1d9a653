"""Config plumbing shared by ``python -m samenav.train`` / ``samenav.eval`` and in-process callers (tests, tables).

The entry points compose ``conf/train.yaml`` / ``conf/eval.yaml`` with Hydra; ``compose_config`` gives the same
config without a command line (the run folder set explicitly), so a test or ``samenav.tables`` runs exactly what the
CLI would run.
"""

from __future__ import annotations

import netrc
import os
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict

from samenav import CONF_DIR


def wandb_offline() -> bool:
    """wandb runs offline unless the user asked for online (``WANDB_MODE``) or is logged in (API key / netrc)."""
    mode = os.environ.get("WANDB_MODE", "").strip().lower()
    if mode:
        return mode not in ("online", "run")
    if os.environ.get("WANDB_API_KEY"):
        return False
    try:
        hosts = netrc.netrc().hosts
    except (OSError, netrc.NetrcParseError):
        return True
    return not any("wandb" in host for host in hosts)


def register_resolvers() -> None:
    from samenav.report.naming import register as register_naming
    from samenav.tasks import register_configs

    register_configs()  # the `task` group from the task registry and ${samenav.num_tasks:}

    if not OmegaConf.has_resolver("samenav.wandb_offline"):
        OmegaConf.register_new_resolver("samenav.wandb_offline", wandb_offline)
    register_naming()  # run_name / run_group / run_tags (conf/train.yaml)


def compose_config(
    config_name: str, overrides: Sequence[str] = (), output_dir: str | Path | None = None
) -> DictConfig:
    """Compose ``conf/{config_name}.yaml`` with ``overrides`` as the CLI would; ``output_dir`` is the run folder.

    The Hydra runtime node is filled in (``HydraConfig`` is set), so ``${hydra:...}`` interpolations resolve.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    register_resolvers()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name=config_name, overrides=list(overrides), return_hydra_config=True)
    out = Path(output_dir) if output_dir is not None else Path(cfg.hydra.run.dir)
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(out.resolve())
        cfg.hydra.job.name = config_name
    HydraConfig.instance().set_config(cfg)
    return cfg


__all__ = ["CONF_DIR", "compose_config", "register_resolvers", "wandb_offline"]
