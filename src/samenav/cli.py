"""Hydra entry points with the project's exit codes (0 done, 2 user error, 3 divergence; docs/runs.md)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import hydra
from omegaconf import DictConfig

from samenav import CONF_DIR


def hydra_command(config_name: str, body: Callable[[DictConfig], int | None],
                  config_path: Path | None = None) -> Callable[[], None]:
    """A Hydra entry point on ``conf/<config_name>.yaml`` whose bad overrides exit 2, as every user error does.

    Hydra reports an override it cannot apply (unknown key, unknown group option) in one message and exits 1, the
    code of a crash. ``body`` runs only once the config has composed, so an exit 1 before it is a user error; a
    non-zero code ``body`` returns is the command's exit status.
    """
    from samenav.tasks import register_configs

    register_configs()  # the `task` group (step budgets) comes from the task registry, not a YAML copy
    started = False

    @hydra.main(config_path=str(config_path or CONF_DIR), config_name=config_name, version_base="1.3")
    def _main(cfg: DictConfig) -> None:
        nonlocal started
        started = True
        code = body(cfg)
        if code:
            sys.exit(code)

    def run() -> None:
        try:
            _main()
        except SystemExit as exit_:
            if exit_.code == 1 and not started:
                raise SystemExit(2) from None
            raise

    return run


__all__ = ["hydra_command"]
