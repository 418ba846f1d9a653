"""The run errors (:mod:`samenav.errors`, the lowest layer, where data, sim and agent can raise them too), under the
name the entry points and tests have always imported them by."""

from samenav.errors import (
    EXIT_DIVERGED,
    EXIT_SIGTERM,
    EXIT_USER_ERROR,
    CheckpointMismatchError,
    CheckpointNotFoundError,
    CheckpointWriteError,
    ConfigError,
    DataNotFoundError,
    DivergenceError,
    NonFiniteGradientError,
    NonFiniteLossError,
    NonFiniteProbabilityError,
    RunFolderError,
    RunTerminated,
    SamenavRunError,
)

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
