"""Helpers for the pretraining tests: the tiny world, its MRC targets, and fast pretraining configs on it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from omegaconf import DictConfig

# added to the shared smoke overrides (tests/conftest.py)
FAST = ["~callbacks.progress", "trainer.enable_progress_bar=false", "data.heldout_max_episodes=2"]


@pytest.fixture(scope="session")
def view_classes_file(tiny_world: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny world's MRC targets, written outside the shared world folder."""
    from samenav.world.writers.view_classes import write_view_classes

    return write_view_classes(tiny_world, tmp_path_factory.mktemp("mrc") / "view_classes.hdf5")


@pytest.fixture
def fast_overrides(smoke_overrides: list[str], view_classes_file: Path) -> list[str]:
    """The command-line overrides of a fast pretraining run on the tiny world."""
    return [*smoke_overrides, *FAST, f"data.mrc_targets={view_classes_file}"]


@pytest.fixture
def pretrain_cfg(fast_overrides: list[str]) -> Callable[..., DictConfig]:
    """``pretrain_cfg(run_dir, *overrides)``: the config of a fast pretraining run on the tiny world."""
    from samenav.pretrain.config import compose_pretrain_config

    def make(run_dir: Path, *overrides: str) -> DictConfig:
        return compose_pretrain_config([*fast_overrides, *overrides], run_dir)

    return make


@pytest.fixture(scope="session")
def world_data(tiny_world: Path):
    """A pretraining datamodule on the tiny world (R2R, REVERIE and ScaleVLN sources), set up."""
    from samenav.pretrain.data import PretrainDataModule

    dm = PretrainDataModule(sources={"r2r": 1, "reverie": 1, "scalevln": 1}, root=tiny_world, heldout_max_episodes=4)
    dm.setup("fit")
    return dm


@pytest.fixture(scope="module")
def pretrained(smoke_run: Callable[..., Path], view_classes_file: Path) -> Path:
    """The folder of a finished two-step pretraining run (validated at step 2): policy.pt, checkpoints."""
    return smoke_run("pretrain", *FAST, f"data.mrc_targets={view_classes_file}", "trainer.max_steps=2",
                     "trainer.val_check_interval=2")
