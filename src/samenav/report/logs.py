"""The whole composed config as every logger's hyperparameters (wandb config, CSV / TensorBoard hparams.yaml).

Lightning logs only the module's own hyperparameters (model, moe, algo, optim); a lab searching its runs needs the
rest too (data mixture, profile, trainer, seed, ``run_name`` / ``run_group`` / ``run_tags``). The run writes its
resolved config to ``config.json`` before training starts (``samenav.train.run``); this callback logs that file
once, when fitting starts, on rank zero.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import lightning as L

CONFIG_FILE = "config.json"


class LogRunConfig(L.Callback):
    """Log ``<output_dir>/config.json`` to every logger as hyperparameters when fitting starts."""

    def __init__(self, output_dir: str | Path) -> None:
        self.output_dir = Path(output_dir)

    def on_fit_start(self, trainer: L.Trainer, pl_module: Any) -> None:
        if not trainer.is_global_zero or not trainer.loggers:
            return
        path = self.output_dir / CONFIG_FILE
        try:
            config = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise RuntimeError(f"{path}: the run's config is not readable ({err}); it is written before fit") from None
        for logger in trainer.loggers:
            logger.log_hyperparams(config)


__all__ = ["LogRunConfig"]
