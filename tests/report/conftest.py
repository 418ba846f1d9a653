"""A finished smoke run (tiny world, two tasks, a few episodes) whose end-of-run report the tests look at."""

from __future__ import annotations

from pathlib import Path

import pytest

RUN = [
    "profile=smoke",
    "logger=csv",
    "trainer.enable_model_summary=false",
    "data.val_splits=[val_unseen]",
    "data.val_tasks=[r2r,reverie]",
    "data.val_max_episodes=2",
    "data.val_batch_size=4",
    "data.batch_size=2",
    "eval_splits=[val_unseen]",
    "eval_max_episodes=2",
    "torch_threads=1",
    "trainer.max_steps=2",
    "trainer.val_check_interval=1",
    "+callbacks.progress.write_every_s=0",
    "report=true",
]


@pytest.fixture(scope="session")
def finished_run(tiny_world: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder of a finished two-step run, its report written by the run itself (``report=true``)."""
    from samenav.train.config import compose_config
    from samenav.train.run import train

    out = tmp_path_factory.mktemp("report_run")
    train(compose_config("train", [*RUN, f"data.root={tiny_world}"], out))
    return out
