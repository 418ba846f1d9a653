"""Training callbacks beyond Lightning's own (conf/callbacks wires them up).

``LastCheckpoint`` keeps ``checkpoints/last.ckpt`` current: every ``every_n_train_steps`` steps, after every
validation (so the best-checkpoint bookkeeping survives a restart) and when training ends (Lightning's
``ModelCheckpoint`` skips the final step when an earlier ``last`` exists), so ``ckpt_path=last`` loses at most
``every_n_train_steps`` steps of a killed run and a finished run can be extended exactly.

``RoutingStatsLogger`` sends the MoE routing statistics (expert shares and usage entropy per task and router) to
the loggers after every validation and keeps ``routing_val.json`` / ``routing_train.json`` in the run folder, the
input of the paper's routing figures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint

from samenav.train.compute import configure
from samenav.train.results import atomic_write_json
from samenav.train.routing_stats import RoutingStats


class ComputeSettings(L.Callback):
    """:func:`samenav.train.compute.configure` in each process that trains (threads stay Lightning's per rank)."""

    def __init__(self, matmul_precision: str = "highest") -> None:
        self.matmul_precision = matmul_precision

    def setup(self, trainer: L.Trainer, pl_module: Any, stage: str) -> None:
        configure(matmul_precision=self.matmul_precision)


class LastCheckpoint(ModelCheckpoint):
    """``last.ckpt`` only (no top-k), every ``every_n_train_steps`` steps and at the end of training."""

    def __init__(self, dirpath: str | Path, every_n_train_steps: int = 100) -> None:
        super().__init__(dirpath=dirpath, save_top_k=0, save_last=True, every_n_train_steps=every_n_train_steps,
                         enable_version_counter=False)  # fmt: skip

    def on_validation_end(self, trainer: L.Trainer, pl_module: Any) -> None:
        """Save again after validation: the best-checkpoint state changed, and a resumed run must not lose it."""
        from lightning.pytorch.trainer.states import TrainerFn

        if trainer.fast_dev_run or trainer.sanity_checking or trainer.state.fn != TrainerFn.FITTING:
            return
        self._save_last_checkpoint(trainer, self._monitor_candidates(trainer))

    def on_train_end(self, trainer: L.Trainer, pl_module: Any) -> None:
        if self._should_skip_saving_checkpoint(trainer):
            return
        self._save_last_checkpoint(trainer, self._monitor_candidates(trainer))


class RoutingStatsLogger(L.Callback):
    """Log and save routing statistics of validation (argmax rollouts) and of training since the last validation."""

    def __init__(self, output_dir: str | Path | None = None) -> None:
        self.output_dir = None if output_dir is None else Path(output_dir)

    def on_validation_end(self, trainer: L.Trainer, pl_module: Any) -> None:
        if trainer.sanity_checking:
            return
        stats = {"val": getattr(pl_module, "routing_val", None), "train": getattr(pl_module, "routing_train", None)}
        scalars: dict[str, float] = {}
        for name, st in stats.items():
            if isinstance(st, RoutingStats) and st:
                scalars.update(st.scalars(f"routing/{name}"))
        if trainer.is_global_zero:
            for logger in trainer.loggers:
                if scalars:
                    logger.log_metrics(scalars, step=trainer.global_step)
            if self.output_dir is not None:
                for name, st in stats.items():
                    if isinstance(st, RoutingStats) and st:
                        payload = {"step": trainer.global_step, "counts": st.to_json()}
                        atomic_write_json(self.output_dir / f"routing_{name}.json", payload)
        if isinstance(stats["train"], RoutingStats):
            pl_module.routing_train = RoutingStats()


__all__ = ["LastCheckpoint", "RoutingStatsLogger"]
