"""Training callbacks beyond Lightning's own (conf/callbacks wires them up), and the CSV logger (conf/logger).

``LastCheckpoint`` keeps ``checkpoints/last.ckpt`` current at points a resume continues exactly from, so
``ckpt_path=last`` loses at most ``every_n_train_steps`` steps (and one validation) of a killed run and a finished
run can be extended exactly. ``CSVLogger`` appends ``csv/metrics.csv`` across resumes instead of deleting it.

``RoutingStatsLogger`` sends the MoE routing statistics (expert shares and usage entropy per task and router) to
the loggers after every validation and keeps ``routing_val.json`` / ``routing_train.json`` in the run folder, the
input of the paper's routing figures.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import lightning as L
from lightning.pytorch.callbacks import Checkpoint, ModelCheckpoint
from lightning.pytorch.loggers import Logger
from lightning.pytorch.utilities import rank_zero_only

from samenav.train.checkpoints import write_atomically
from samenav.train.compute import configure
from samenav.train.results import atomic_write_json
from samenav.train.routing_stats import RoutingStats


class ComputeSettings(L.Callback):
    """:func:`samenav.train.compute.configure` in each process that trains (threads stay Lightning's per rank)."""

    def __init__(self, matmul_precision: str = "highest") -> None:
        self.matmul_precision = matmul_precision

    def setup(self, trainer: L.Trainer, pl_module: Any, stage: str) -> None:
        configure(matmul_precision=self.matmul_precision)


class LastCheckpoint(Checkpoint):
    """``checkpoints/last.ckpt``, the point ``ckpt_path=last`` resumes from, written at moments a resume can
    continue exactly from (through the trainer's :class:`~samenav.train.checkpoints.AtomicCheckpointIO`):

    * every ``every_n_train_steps`` steps, at the end of the step, unless a validation follows it;
    * after every validation, so the best-checkpoint bookkeeping it changed survives a restart;
    * on SIGTERM between steps (where Lightning stops a terminated run; one inside a validation leaves the
      previous checkpoint, since the validation must run again) and when training ends.

    Data parallel (more than one rank), Lightning's SIGTERM handling does not hold: its handler runs a collective
    inside the signal handler (out of step with the other ranks' collectives), a spawned rank's
    ``SIGTERMException`` is a ``SystemExit`` that ends it silently (the main process then waits for a result that
    never comes), and spawned ranks never call ``on_exception``. So with several ranks this callback takes SIGTERM
    over: the handler only notes it (and passes it on to the ranks this process launched), the ranks agree after
    every step and validation (a max all-reduce of the flag), and once one has it they all save ``last.ckpt`` at the
    same point -- after the step, or after its validation when one follows -- and raise ``RunTerminated``.

    Lightning resumes a checkpoint written at the end of a step as "this step and its validation are done": a kill
    during that validation would resume without it (another best checkpoint, other final metrics). So a step
    that validates is saved once, after its validation. Lightning's ``ModelCheckpoint(save_last=True,
    every_n_train_steps=N)`` saves at the end of the step and then skips the after-validation save of the same
    step, and ``OnExceptionCheckpoint`` saves on every exception (a half-done step, a diverged one) and deletes
    its file when the run ends; neither gives a resumable point, so this callback decides when and calls the
    trainer's public ``save_checkpoint``. The best checkpoint stays Lightning's ``ModelCheckpoint``.
    """

    def __init__(self, dirpath: str | Path, every_n_train_steps: int = 100, filename: str = "last") -> None:
        if int(every_n_train_steps) < 1:
            raise ValueError(f"callbacks.last.every_n_train_steps must be a positive number of steps, got "
                             f"{every_n_train_steps}")  # fmt: skip
        self.dirpath = Path(dirpath)
        self.every_n_train_steps = int(every_n_train_steps)
        self.path = self.dirpath / f"{filename}.ckpt"
        self.saved_step = -1  # global step of the newest last.ckpt (restored with it: no second save on resume)
        self.sigterm = False  # data parallel: this rank got SIGTERM (the ranks agree on it after each step)
        self._stop_after_validation = False
        self._trainer: L.Trainer | None = None

    def state_dict(self) -> dict[str, Any]:
        return {"saved_step": self.saved_step}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.saved_step = int(state_dict.get("saved_step", -1))

    @staticmethod
    def _fitting(trainer: L.Trainer) -> bool:
        from lightning.pytorch.trainer.states import TrainerFn

        return not (trainer.fast_dev_run or trainer.sanity_checking or trainer.state.fn != TrainerFn.FITTING)

    def save(self, trainer: L.Trainer) -> None:
        """Write ``last.ckpt`` for the trainer's current step (once per step)."""
        if self.saved_step == trainer.global_step:
            return
        self.saved_step = trainer.global_step  # before the save: the checkpoint holds this callback's state
        trainer.save_checkpoint(self.path)

    # -- SIGTERM with several ranks (see the class docstring) ------------------------------------------------------
    def on_train_start(self, trainer: L.Trainer, pl_module: Any) -> None:
        if trainer.world_size > 1 and self._fitting(trainer) and threading.current_thread() is threading.main_thread():
            self._trainer, self.sigterm, self._stop_after_validation = trainer, False, False
            signal.signal(signal.SIGTERM, self._note_sigterm)  # Lightning puts its own back at teardown

    def _note_sigterm(self, signum: int, frame: Any) -> None:
        if not self.sigterm:
            self.sigterm = True
            launcher = self._trainer.strategy.launcher if self._trainer is not None else None
            if launcher is not None:  # ranks this process started (a subprocess launcher's rank 0); else a no-op
                launcher.kill(signum)

    def _all_stop(self, trainer: L.Trainer) -> bool:
        """Whether any rank got SIGTERM: a collective, so every rank calls it at the same points."""
        import torch
        import torch.distributed as dist

        if self._trainer is None or not (dist.is_available() and dist.is_initialized()):
            return False
        flag = torch.tensor([1.0 if self.sigterm else 0.0], device=trainer.strategy.root_device)
        dist.all_reduce(flag, op=dist.ReduceOp.MAX)
        return bool(flag.item())

    def _terminate(self, trainer: L.Trainer) -> None:
        from samenav.errors import RunTerminated

        self.save(trainer)
        raise RunTerminated(f"terminated (SIGTERM) at global step {trainer.global_step}, last.ckpt saved there")

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: Any, outputs: Any, batch: Any,
                           batch_idx: int) -> None:  # fmt: skip
        if not self._fitting(trainer):
            return
        if self._all_stop(trainer):
            if not validates_after_this_batch(trainer):
                self._terminate(trainer)
            self._stop_after_validation = True  # a checkpoint before the validation would resume without it
        elif trainer.global_step % self.every_n_train_steps == 0 and not validates_after_this_batch(trainer):
            self.save(trainer)

    def on_validation_end(self, trainer: L.Trainer, pl_module: Any) -> None:
        if self._fitting(trainer):
            self.save(trainer)
            if self._stop_after_validation or self._all_stop(trainer):
                self._terminate(trainer)

    def on_train_end(self, trainer: L.Trainer, pl_module: Any) -> None:
        if self._fitting(trainer):
            self.save(trainer)

    def on_exception(self, trainer: L.Trainer, pl_module: Any, exception: BaseException) -> None:
        """SIGTERM between steps only: there Lightning stops as cleanly as at the end of a step. A SIGTERM inside
        a validation stops it half done (its predictions so far live only in memory), and any other exception
        may come mid-step or from a diverged one: the last checkpoint written stays the resume point."""
        from lightning.pytorch.utilities.exceptions import SIGTERMException

        if isinstance(exception, SIGTERMException) and self._fitting(trainer) and not trainer.validating:
            self.save(trainer)


def validates_after_this_batch(trainer: L.Trainer) -> bool:
    """Whether Lightning validates after the training batch that just ended (its rule for step-based validation:
    every ``val_check_interval`` batches, and before a stop such as ``max_time`` running out)."""
    if not trainer.enable_validation:
        return False
    if trainer.should_stop:
        return True
    every = trainer.val_check_batch
    if not isinstance(every, int) or every < 1:
        return False
    loop = trainer.fit_loop.epoch_loop
    index = loop.total_batch_idx if trainer.check_val_every_n_epoch is None else loop.batch_idx
    return (index + 1) % every == 0


def check_checkpoint_order(callbacks: Sequence[Any]) -> None:
    """``last.ckpt`` must be written after the best checkpoint's bookkeeping of the same validation, or a resumed
    run would compare against a stale best score."""
    last = [i for i, c in enumerate(callbacks) if isinstance(c, LastCheckpoint)]
    best = [i for i, c in enumerate(callbacks) if isinstance(c, ModelCheckpoint)]
    if last and best and max(best) > min(last):
        raise ValueError("callbacks: the ModelCheckpoint callbacks must come before LastCheckpoint "
                         "(callbacks.best before callbacks.last)")  # fmt: skip


class CSVLogger(Logger):
    """``csv/metrics.csv``: one row per logged step, appended across resumes.

    Lightning's ``CSVLogger`` deletes ``metrics.csv`` whenever it starts in a folder that has one, so a resumed run
    lost its whole curve. This one appends (a resumed run's replayed steps appear again, the later rows are the
    ones the run continued from), rewrites the file only when a new column appears, and then atomically, and cuts
    a row torn by a kill before appending after it.
    """

    def __init__(self, save_dir: str | Path, name: str = "csv", version: str | int | None = "",
                 flush_logs_every_n_steps: int = 100) -> None:  # fmt: skip
        super().__init__()
        self._save_dir = Path(save_dir)
        self._name = name or ""
        self._version = "" if version is None else version
        self._flush_every = max(1, int(flush_logs_every_n_steps))
        self._rows: list[dict[str, Any]] = []
        self._hparams: dict[str, Any] = {}

    @property
    def name(self) -> str:
        return self._name

    @property
    def version(self) -> str | int:
        return self._version

    @property
    def save_dir(self) -> str:
        return str(self._save_dir)

    @property
    def log_dir(self) -> str:
        return str(self._save_dir / self._name / str(self._version))

    @property
    def metrics_file(self) -> Path:
        return Path(self.log_dir) / "metrics.csv"

    @rank_zero_only
    def log_hyperparams(self, params: Any, *args: Any, **kwargs: Any) -> None:
        """``hparams.yaml`` beside ``metrics.csv`` (as Lightning's CSVLogger writes it), merged with earlier
        calls and replaced atomically."""
        from argparse import Namespace

        from lightning.pytorch.core.saving import save_hparams_to_yaml

        self._hparams.update(vars(params) if isinstance(params, Namespace) else dict(params or {}))
        path = Path(self.log_dir) / "hparams.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            save_hparams_to_yaml(tmp, self._hparams)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)

    @rank_zero_only
    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None) -> None:
        row = {k: v.item() if hasattr(v, "item") else v for k, v in metrics.items()}
        row["step"] = len(self._rows) if step is None else step
        self._rows.append(row)
        if len(self._rows) >= self._flush_every:
            self.save()

    @rank_zero_only
    def save(self) -> None:
        if not self._rows:
            return
        path = self.metrics_file
        path.parent.mkdir(parents=True, exist_ok=True)
        header = _csv_header(path)
        keys = sorted(set(header or ()).union(*self._rows))
        if header is not None and set(keys) != set(header):  # a new column: rewrite the whole file, atomically
            with open(path, newline="") as f:
                old = list(csv.DictReader(f))
            write_atomically(path, lambda b: _write_csv(b, keys, [*old, *self._rows]))
        else:
            with open(path, "a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=header or keys)
                if header is None:
                    writer.writeheader()
                writer.writerows(self._rows)
                f.flush()
                os.fsync(f.fileno())
        self._rows = []

    @rank_zero_only
    def finalize(self, status: str) -> None:
        self.save()


def _csv_header(path: Path) -> list[str] | None:
    """The columns of an existing ``metrics.csv`` (None: no file yet); a row torn by a kill is cut off first."""
    if not path.is_file() or path.stat().st_size == 0:
        return None
    with open(path, "rb+") as f:
        data = f.read()
        if not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)
    with open(path, newline="") as f:
        return next(csv.reader(f), None)


def _write_csv(f: IO[bytes], keys: list[str], rows: list[dict[str, Any]]) -> None:
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=keys)
    writer.writeheader()
    writer.writerows(rows)
    f.write(text.getvalue().encode())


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


__all__ = ["CSVLogger", "ComputeSettings", "LastCheckpoint", "RoutingStatsLogger", "check_checkpoint_order",
           "validates_after_this_batch"]
