"""Helpers for the training tests: compose ``conf/train.yaml`` / ``conf/eval.yaml`` as the CLI does, on the tiny world.

``FAST`` keeps each run to a few seconds: the smoke profile, CSV logging, no progress bar, validation and the final
evaluation on val_unseen only, a few episodes each.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from omegaconf import DictConfig

from samenav.train.config import compose_config

FAST = [
    "profile=smoke",
    "logger=csv",
    "~callbacks.progress",
    "trainer.enable_progress_bar=false",
    "trainer.enable_model_summary=false",
    "data.val_splits=[val_unseen]",
    "data.val_max_episodes=2",
    "data.val_batch_size=4",
    "data.batch_size=2",
    "eval_splits=[val_unseen]",
    "eval_max_episodes=3",
    "torch_threads=1",
    "report=false",  # the run report has its own tests (tests/report)
]


@pytest.fixture(scope="session")
def fast_overrides(tiny_world: Path) -> list[str]:
    """``FAST`` on the tiny world, as command-line overrides (for tests that run ``python -m samenav.train``)."""
    return [*FAST, f"data.root={tiny_world}"]


@pytest.fixture
def train_cfg(tiny_world: Path) -> Callable[..., DictConfig]:
    """``train_cfg(run_dir, *overrides)``: the training config of a fast run on the tiny world."""

    def make(run_dir: Path, *overrides: str) -> DictConfig:
        return compose_config("train", [*FAST, f"data.root={tiny_world}", *overrides], run_dir)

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
def finished_run(tiny_world: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder of a finished one-step run (tiny model): metrics.json, best.ckpt, last.ckpt, submissions."""
    from samenav.train.run import train

    out = tmp_path_factory.mktemp("finished")
    train(compose_config("train", [*FAST, f"data.root={tiny_world}", "trainer.max_steps=1",
                                   "trainer.val_check_interval=1"], out))  # fmt: skip
    return out
