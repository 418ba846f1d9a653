"""Progress that tells the truth: the training bar sized by the run's real budget, and a sweep's rows and ETA.

``BudgetProgressBar`` (``callbacks.progress``) replaces Lightning's epoch bar, which knows nothing of an endless
loader's budget: with a step budget (``trainer.max_steps``) it counts global steps to ``max_steps`` (a resumed run
starts where it stopped, its rate from this session's steps); with a wall-clock budget (``trainer.max_time``) it fills
with the training time and says how much is left, the step count beside it. Every ``write_every_s`` rank zero also
writes ``progress.json`` in the run folder (step, budget, elapsed, ETA), which ``samenav.tables.reproduce`` reads to
show the running row's own progress. Nothing here touches a device tensor: the bar shows what Lightning already
holds on the host (its progress-bar metrics are synced only at ``log_every_n_steps``).

``SweepProgress`` is the reproduce side: rows done / total, the running rows' ``progress.json`` and an ETA from the
mean wall time of the rows done.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from lightning.pytorch.callbacks import Timer, TQDMProgressBar


def format_duration(seconds: float | None) -> str:
    """``12.3 s``, ``4m 05s``, ``2h 07m``; ``–`` for an unknown duration (the run report and the tables alike)."""
    if seconds is None:
        return "–"
    s = round(seconds)
    if s < 60:
        return f"{seconds:.1f} s"
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h {m:02d}m" if h else f"{m}m {s:02d}s"


PROGRESS_FILE = "progress.json"


def _timer(trainer: Any) -> Timer | None:
    """Lightning's ``Timer`` that enforces ``trainer.max_time``, if one is set."""
    return next((cb for cb in trainer.callbacks if isinstance(cb, Timer) and cb.time_remaining() is not None), None)


class BudgetProgressBar(TQDMProgressBar):
    """The training bar in the budget's own unit: steps to ``max_steps``, or seconds to ``max_time``."""

    def __init__(self, refresh_rate: int = 1, process_position: int = 0, leave: bool = False,
                 output_dir: str | Path | None = None, write_every_s: float = 10.0) -> None:  # fmt: skip
        super().__init__(refresh_rate=refresh_rate, process_position=process_position, leave=leave)
        self.output_dir = None if output_dir is None else Path(output_dir)
        self.write_every_s = float(write_every_s)
        self._start_step = 0
        self._started = 0.0
        self._written = 0.0

    # -- what the budget is ----------------------------------------------------------------------------------
    def budget(self, trainer: Any) -> dict[str, Any]:
        """``{"kind": "steps" | "time", "step", "max_steps", "elapsed_s", "total_s", "eta_s"}`` of the run now."""
        step = int(trainer.global_step)
        max_steps = int(trainer.max_steps) if trainer.max_steps and trainer.max_steps > 0 else None
        timer = _timer(trainer)
        info: dict[str, Any] = {"step": step, "max_steps": max_steps, "updated": time.time()}
        session = time.monotonic() - self._started if self._started else 0.0
        done = step - self._start_step
        step_eta = (max_steps - step) * session / done if max_steps and done > 0 and session > 0 else None
        if timer is not None:
            elapsed, remaining = float(timer.time_elapsed("train")), float(timer.time_remaining("train") or 0.0)
            total, time_left = elapsed + remaining, max(0.0, remaining)
            info.update(kind="time", elapsed_s=elapsed, total_s=total,
                        eta_s=min(time_left, step_eta) if step_eta is not None else time_left)  # fmt: skip
        else:
            info.update(kind="steps", elapsed_s=session, total_s=None, eta_s=step_eta)
        return info

    # -- Lightning hooks -------------------------------------------------------------------------------------
    def on_train_start(self, trainer: Any, pl_module: Any) -> None:
        super().on_train_start(trainer, pl_module)
        self._start_step = int(trainer.global_step)
        self._started = time.monotonic()

    def on_train_epoch_start(self, trainer: Any, *_: Any) -> None:
        bar = self.train_progress_bar
        info = self.budget(trainer)
        bar.reset()
        if info["kind"] == "time":
            bar.total = int(info["total_s"])
            bar.bar_format = "{desc}{percentage:3.0f}%|{bar}|{postfix}"
            bar.set_description("train (time budget)")
        else:
            bar.total = info["max_steps"]
            bar.initial = bar.n = info["step"]  # a resumed run: its rate and ETA from this session's steps
            bar.set_description("train steps")

    def on_train_batch_end(self, trainer: Any, pl_module: Any, outputs: Any, batch: Any, batch_idx: int) -> None:
        info = self.budget(trainer)
        bar = self.train_progress_bar
        if bar is not None and self._should_update(info["step"], bar.total or 0):
            self._show(trainer, pl_module, info)
        self._write(trainer, info)

    def on_validation_end(self, trainer: Any, pl_module: Any) -> None:
        """Lightning puts the metrics alone back on the training bar after validation: put the budget back too."""
        super().on_validation_end(trainer, pl_module)
        if self._train_progress_bar is not None and not trainer.sanity_checking:
            self._show(trainer, pl_module, self.budget(trainer))

    def _show(self, trainer: Any, pl_module: Any, info: dict[str, Any]) -> None:
        bar = self.train_progress_bar
        metrics = self.get_metrics(trainer, pl_module)
        if info["kind"] == "time":
            bar.n = min(int(info["elapsed_s"]), bar.total or 0)
            rate = (info["step"] - self._start_step) / max(time.monotonic() - self._started, 1e-9)
            steps = f"step {info['step']}" + (f"/{info['max_steps']}" if info["max_steps"] else "")
            text = (f"{format_duration(info['elapsed_s'])} of {format_duration(info['total_s'])}, "
                    f"{format_duration(info['eta_s'])} left, {steps}, {rate:.2f} it/s")  # fmt: skip
            shown = [f"{k}={bar.format_num(v) if isinstance(v, int | float) else v}" for k, v in metrics.items()]
            bar.set_postfix_str(", ".join([text, *shown]), refresh=False)
        else:
            bar.n = info["step"]
            bar.set_postfix(metrics, refresh=False)
        bar.refresh()

    def on_train_epoch_end(self, trainer: Any, pl_module: Any) -> None:
        """Keep the budget's postfix (Lightning's would replace it with the metrics alone)."""
        if self._leave:
            self.train_progress_bar.close()

    def on_train_end(self, trainer: Any, pl_module: Any) -> None:
        self._write(trainer, {**self.budget(trainer), "eta_s": 0.0, "finished": True}, force=True)
        super().on_train_end(trainer, pl_module)

    def _write(self, trainer: Any, info: dict[str, Any], force: bool = False) -> None:
        if self.output_dir is None or not trainer.is_global_zero:
            return
        now = time.monotonic()
        if not force and now - self._written < self.write_every_s:
            return
        self._written = now
        from samenav.atomic import atomic_write_json

        atomic_write_json(self.output_dir / PROGRESS_FILE, info)


def read_progress(run_dir: Path) -> dict[str, Any] | None:
    """A run folder's ``progress.json`` (None while there is none, or while it is being replaced)."""
    try:
        data = json.loads((Path(run_dir) / PROGRESS_FILE).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def describe_progress(info: dict[str, Any] | None) -> str:
    """``step 120/1800, ETA 12:03`` (or the time budget's ``9:30 of 28:00``) for a row's ``progress.json``."""
    if not info:
        return "starting (no progress.json yet)"
    steps = f"step {info.get('step', '?')}" + (f"/{info['max_steps']}" if info.get("max_steps") else "")
    if info.get("finished"):
        return f"{steps}, training done, evaluating"
    if info.get("kind") == "time":
        spent = f"{format_duration(info.get('elapsed_s'))} of {format_duration(info.get('total_s'))}"
        return f"{spent}, {steps}, {format_duration(info.get('eta_s'))} left"
    return f"{steps}, {format_duration(info.get('eta_s'))} left"


class SweepProgress:
    """Rows done / total of a sweep, the running rows' own progress, and an ETA from the rows done."""

    def __init__(self, total: int, parallel: int = 1) -> None:
        self.total, self.parallel = int(total), max(1, int(parallel))
        self.durations: list[float] = []
        self.running: dict[str, Path] = {}
        self._lock = threading.Lock()

    @property
    def done(self) -> int:
        return len(self.durations)

    def start(self, name: str, path: Path) -> None:
        with self._lock:
            self.running[name] = Path(path)

    def finish(self, name: str, wall_time_s: float) -> None:
        with self._lock:
            self.running.pop(name, None)
            self.durations.append(float(wall_time_s))

    def eta_s(self) -> float | None:
        """Rows left x the mean wall time of the rows done, over the jobs that run at once (None before one ends)."""
        if not self.durations:
            return None
        left = self.total - self.done
        return sum(self.durations) / len(self.durations) * -(-left // self.parallel)

    def summary(self) -> str:
        eta = self.eta_s()
        return f"rows done {self.done}/{self.total}" + ("" if eta is None else f", ETA {format_duration(eta)}")

    def status(self) -> str:
        """The summary and each running row's own progress (one line)."""
        with self._lock:
            running = dict(self.running)
        rows = "; ".join(f"{name}: {describe_progress(read_progress(path))}" for name, path in running.items())
        return self.summary() + (f"; running {rows}" if rows else "")

    @contextmanager
    def heartbeat(self, log: Callable[[str], None], every_s: float = 60.0) -> Iterator[SweepProgress]:
        """Log :meth:`status` every ``every_s`` seconds while the sweep runs (a thread; stops with the block)."""
        stop = threading.Event()

        def beat() -> None:
            while not stop.wait(every_s):
                if self.running:
                    log(self.status())

        thread = threading.Thread(target=beat, name="sweep-progress", daemon=True)
        thread.start()
        try:
            yield self
        finally:
            stop.set()
            thread.join(timeout=5)


__all__ = ["PROGRESS_FILE", "BudgetProgressBar", "SweepProgress", "describe_progress", "read_progress"]
