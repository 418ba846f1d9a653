"""A finished smoke run (tiny world, two tasks, a few episodes) whose end-of-run report the tests look at."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

RUN = [  # added to the shared smoke overrides (tests/conftest.py)
    "data.val_splits=[val_unseen]",
    "data.val_tasks=[r2r,reverie]",
    "data.val_max_episodes=2",
    "eval_splits=[val_unseen]",
    "eval_max_episodes=2",
    "trainer.max_steps=2",
    "trainer.val_check_interval=1",
    "+callbacks.progress.write_every_s=0",
    "report=true",
]


@pytest.fixture(scope="session")
def finished_run(smoke_run: Callable[..., Path]) -> Path:
    """The folder of a finished two-step run, its report written by the run itself (``report=true``)."""
    return smoke_run("train", *RUN)
