"""Helpers for the training tests: compose ``conf/train.yaml`` / ``conf/eval.yaml`` as the CLI does, on the tiny world.

``FAST`` keeps each run to a few seconds: the shared smoke overrides (tests/conftest.py: smoke profile, CSV logging,
small batches), plus no progress bar, validation and the final evaluation on val_unseen only, a few episodes each.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from omegaconf import DictConfig

from samenav.train.config import compose_config

FAST = [  # added to the shared smoke overrides (tests/conftest.py)
    "~callbacks.progress",  # and so no progress bar
    "trainer.enable_progress_bar=false",
    "data.val_splits=[val_unseen]",
    "data.val_max_episodes=2",
    "eval_splits=[val_unseen]",
    "eval_max_episodes=3",
    "report=false",  # the run report has its own tests (tests/report)
]


@pytest.fixture(scope="session")
def fast_overrides(smoke_overrides: list[str]) -> list[str]:
    """``FAST`` on the tiny world, as command-line overrides (for tests that run ``python -m samenav.train``)."""
    return [*smoke_overrides, *FAST]


@pytest.fixture
def train_cfg(fast_overrides: list[str]) -> Callable[..., DictConfig]:
    """``train_cfg(run_dir, *overrides)``: the training config of a fast run on the tiny world."""

    def make(run_dir: Path, *overrides: str) -> DictConfig:
        return compose_config("train", [*fast_overrides, *overrides], run_dir)

    return make


@pytest.fixture
def eval_cfg(tiny_world: Path) -> Callable[..., DictConfig]:
    """``eval_cfg(run_dir, *overrides)``: the evaluation config on the tiny world (val_unseen, a few episodes)."""

    def make(run_dir: Path, *overrides: str) -> DictConfig:
        base = ["profile=smoke", f"data.root={tiny_world}", "splits=[val_unseen]", "max_episodes=4",
                "torch_threads=1", "report=false"]
        return compose_config("eval", [*base, *overrides], run_dir)

    return make


@pytest.fixture(scope="module")
def finished_run(smoke_run: Callable[..., Path]) -> Path:
    """The folder of a finished one-step run (tiny model): metrics.json, best.ckpt, last.ckpt, submissions."""
    return smoke_run("train", *FAST, "trainer.max_steps=1", "trainer.val_check_interval=1")
