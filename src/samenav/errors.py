"""Errors the entry points turn into one clear message and an exit code (no traceback).

They live in the lowest layer (docs/architecture.md) so that every layer can raise them: the datamodule a missing
file, the rollout a non-finite probability, training a diverged loss.

Exit codes (docs/runs.md): 0 done, 2 a user error (bad override, missing or malformed file, a run folder in use or
already finished), 3 a diverged run (non-finite loss, gradient or action probability), 143 after SIGTERM (the
run saved ``last.ckpt`` and can be resumed), anything else a crash. Anything not listed here is a bug and keeps
its traceback.
"""

from __future__ import annotations

from collections.abc import Sequence

EXIT_USER_ERROR = 2
EXIT_DIVERGED = 3
EXIT_SIGTERM = 128 + 15


class SamenavRunError(Exception):
    """A problem with the user's input or a run that must stop; ``exit_code`` is what the command returns."""

    exit_code = EXIT_USER_ERROR


class ConfigError(SamenavRunError):
    """An invalid override: unknown task name, inconsistent ratios, bad batching mode ..."""


class DataNotFoundError(SamenavRunError):
    """``data.root`` (or a file the configuration needs under it) does not exist."""


class CheckpointNotFoundError(SamenavRunError):
    """``ckpt_path`` / ``ckpt`` names a file that does not exist."""


class CheckpointMismatchError(SamenavRunError):
    """A checkpoint written by a different model configuration; the message lists the disagreeing tensors."""


class RunFolderError(SamenavRunError):
    """The run folder cannot take this run: in use by another process, finished (and ``overwrite`` not set), not
    writable, or ``ckpt_path=last`` without a run folder to resume."""


class CheckpointWriteError(SamenavRunError):
    """A checkpoint could not be written (disk full, folder removed or made read-only during the run). The run
    stops: training on without a checkpoint would lose the work of every step after the last good one."""

    exit_code = 1


class RunTerminated(SamenavRunError):
    """A data-parallel training stopped by SIGTERM: every rank agreed on the step and saved ``last.ckpt`` there
    first (:class:`samenav.train.callbacks.LastCheckpoint`). An ordinary exception, so a spawned rank reports it
    to the main process (a ``SystemExit`` there would end the rank silently and leave the main process waiting)."""

    exit_code = EXIT_SIGTERM


class DivergenceError(SamenavRunError):
    """Training diverged: a non-finite loss, gradient or action probability. Raised before the optimizer step that
    would spread it into the weights, so the last checkpoint on disk stays finite."""

    exit_code = EXIT_DIVERGED

    def __init__(self, what: str, step: int | None, task: str | None, instr_ids: Sequence[str] = (),
                 detail: str = "") -> None:  # fmt: skip
        ids = list(dict.fromkeys(instr_ids))
        shown = ", ".join(ids[:8]) + (f" ... (+{len(ids) - 8} more)" if len(ids) > 8 else "")
        super().__init__(
            f"non-finite {what}" + (f" at global step {step}" if step is not None else "")
            + (f", task {task!r}" if task is not None else "")
            + (f", instructions [{shown}]" if ids else "") + (f" {detail}" if detail else "")
            + "; stopped before this step's update; no checkpoint is written from here on"
        )  # fmt: skip
        self.what, self.step, self.task, self.instr_ids, self.detail = what, step, task, ids, detail


class NonFiniteLossError(DivergenceError):
    """The loss became NaN or infinite; raised before backward, so the weights and the last checkpoint stay good."""

    def __init__(self, step: int, task: str, value: float, parts: dict[str, float] | None = None,
                 instr_ids: Sequence[str] = ()) -> None:  # fmt: skip
        detail = "" if not parts else "(" + ", ".join(f"{k}={v:.4g}" for k, v in parts.items()) + ")"
        super().__init__(f"training loss {value}", step, task, instr_ids, detail)
        self.value = value


class NonFiniteGradientError(DivergenceError):
    """A gradient became NaN or infinite; raised before the optimizer step (and before clipping hides it)."""


class NonFiniteProbabilityError(DivergenceError):
    """The policy's action distribution holds NaN / inf (exploded weights): sampling from it is meaningless."""


__all__ = [
    "EXIT_DIVERGED",
    "EXIT_SIGTERM",
    "EXIT_USER_ERROR",
    "CheckpointMismatchError",
    "CheckpointNotFoundError",
    "CheckpointWriteError",
    "ConfigError",
    "DataNotFoundError",
    "DivergenceError",
    "NonFiniteGradientError",
    "NonFiniteLossError",
    "NonFiniteProbabilityError",
    "RunFolderError",
    "RunTerminated",
    "SamenavRunError",
]
