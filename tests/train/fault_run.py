"""``python tests/train/fault_run.py MOMENT STEP [overrides]``: ``python -m samenav.train [overrides]`` that kills
itself at a chosen moment, for the fault-injection tests (tests/train/test_faults.py).

MOMENT (the process sends itself SIGKILL unless it says SIGTERM; ``none``: no fault, e.g. the resume):

* ``train_step``: during training step STEP (after its forward pass, before backward);
* ``validation``: during the validation after step STEP (after its first batch);
* ``checkpoint_write``: while ``last.ckpt`` of step STEP is being written (half of its bytes on disk);
* ``best_write``: the same for ``best.ckpt``;
* ``final_eval``: during the final evaluation, after its first split;
* ``sigterm_step`` / ``sigterm_validation`` / ``sigterm_final_eval``: SIGTERM at those moments;
* ``sigterm_main``: SIGTERM to the main process during training step STEP (rank 0's backward), as ``kill PID`` sends
  it: under ``ddp_spawn`` that is the ranks' parent, which runs no rank itself.
"""

from __future__ import annotations

import io
import os
import signal
import sys
from pathlib import Path
from typing import Any

import lightning as L

MOMENTS = ("none", "train_step", "validation", "checkpoint_write", "best_write", "final_eval", "sigterm_step",
           "sigterm_validation", "sigterm_final_eval", "sigterm_main")  # fmt: skip


def die(sig: int = signal.SIGKILL) -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os.kill(os.getpid(), sig)


class Fault(L.Callback):
    """Kills the run in a training step or a validation (the moments a callback hook reaches)."""

    def __init__(self, moment: str, step: int) -> None:
        self.moment, self.step = moment, int(step)
        self.sent = False

    def on_before_backward(self, trainer: L.Trainer, pl_module: Any, loss: Any) -> None:
        if self.moment == "sigterm_main" and trainer.global_step + 1 == self.step and trainer.is_global_zero \
                and not self.sent:
            import multiprocessing

            self.sent = True
            os.kill(os.getppid() if multiprocessing.parent_process() is not None else os.getpid(), signal.SIGTERM)
        if self.moment in ("train_step", "sigterm_step") and trainer.global_step + 1 == self.step and not self.sent:
            self.sent = True
            die(signal.SIGTERM if self.moment == "sigterm_step" else signal.SIGKILL)

    def on_validation_batch_end(self, trainer: L.Trainer, pl_module: Any, *args: Any, **kwargs: Any) -> None:
        if self.moment in ("validation", "sigterm_validation") and trainer.global_step == self.step \
                and not trainer.sanity_checking and not self.sent:
            self.sent = True
            die(signal.SIGTERM if self.moment == "sigterm_validation" else signal.SIGKILL)


def install_write_and_eval_faults(moment: str, step: int) -> None:
    """Kill mid-write of a checkpoint (half its bytes in the temporary file) or mid final evaluation."""
    import samenav.train.checkpoints as checkpoints
    import samenav.train.run as run

    real_write, real_eval = checkpoints.write_atomically, run.evaluate_policy
    target = {"checkpoint_write": "last.ckpt", "best_write": "best.ckpt"}.get(moment)

    def write_atomically(path: Any, write: Any) -> Path:
        if target is None or Path(path).name != target:
            return real_write(path, write)
        buf = io.BytesIO()
        write(buf)
        import torch

        if int(torch.load(io.BytesIO(buf.getvalue()), weights_only=False).get("global_step", -1)) != step:
            return real_write(path, write)

        def half(f: Any) -> None:
            data = buf.getvalue()
            f.write(data[: len(data) // 2])
            f.flush()
            os.fsync(f.fileno())
            die()

        return real_write(path, half)

    def evaluate_policy(*args: Any, splits: list[str], **kwargs: Any) -> Any:
        real_eval(*args, splits=splits[:1], **kwargs)
        die(signal.SIGTERM if moment == "sigterm_final_eval" else signal.SIGKILL)
        return real_eval(*args, splits=splits, **kwargs)  # only if the signal did not end the process

    checkpoints.write_atomically = write_atomically
    if moment in ("final_eval", "sigterm_final_eval"):
        run.evaluate_policy = evaluate_policy


def main() -> None:
    moment, step, overrides = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    if moment not in MOMENTS:
        raise SystemExit(f"unknown moment {moment!r}; moments: {', '.join(MOMENTS)}")
    if moment != "none":
        install_write_and_eval_faults(moment, step)
        overrides += ["+callbacks.fault._target_=__main__.Fault", f"+callbacks.fault.moment={moment}",
                      f"+callbacks.fault.step={step}"]  # fmt: skip
    from samenav.train.__main__ import train_command

    sys.argv = [sys.argv[0], *overrides]
    train_command()


if __name__ == "__main__":
    main()
