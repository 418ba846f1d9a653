"""Errors the entry points turn into one clear message and a non-zero exit code (no traceback).

Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class SamenavRunError(Exception):
    """A problem with the user's input or a run that must stop; ``exit_code`` is what the command returns."""

    exit_code = 2


class ConfigError(SamenavRunError):
    """An invalid override: unknown task name, inconsistent ratios, bad batching mode ..."""


class DataNotFoundError(SamenavRunError):
    """``data.root`` (or a file the configuration needs under it) does not exist."""


class CheckpointNotFoundError(SamenavRunError):
    """``ckpt_path`` / ``ckpt`` names a file that does not exist."""


class CheckpointMismatchError(SamenavRunError):
    """A checkpoint written by a different model configuration; the message lists the disagreeing tensors."""


class NonFiniteLossError(SamenavRunError):
    """The loss became NaN or infinite; raised before the optimizer step so the last checkpoint stays good."""

    exit_code = 3

    def __init__(self, step: int, task: str, value: float, parts: dict[str, float] | None = None) -> None:
        detail = "" if not parts else " (" + ", ".join(f"{k}={v:.4g}" for k, v in parts.items()) + ")"
        super().__init__(
            f"non-finite training loss {value} at global step {step}, task {task!r}{detail}; "
            "stopping; the last good checkpoint is kept"
        )
        self.step, self.task, self.value = step, task, value


__all__ = [
    "CheckpointMismatchError",
    "CheckpointNotFoundError",
    "ConfigError",
    "DataNotFoundError",
    "NonFiniteLossError",
    "SamenavRunError",
]
