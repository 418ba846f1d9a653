"""Shared pytest fixtures.

``tiny_world`` generates the procedural ``tiny`` world once per test session (a few seconds) so that every
reader, environment and training test runs on the real on-disk formats instead of mocks. ``smoke_overrides`` and
``smoke_run`` are the one home of a fast run on it: the overrides every training and pretraining test starts
from, and a finished run's folder built from them (tests/train, tests/pretrain and tests/report add their own).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import torch

SMOKE = [
    "profile=smoke",
    "logger=csv",
    "trainer.enable_model_summary=false",
    "data.batch_size=2",
    "data.val_batch_size=4",
    "torch_threads=1",  # tiny models gain nothing from threads, and on a busy machine every op waits for the pool
]


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Root of a generated ``tiny`` world (seed 0), laid out like ``samenav.data.layout.DataLayout``."""
    from samenav.world import generate

    return generate("tiny", tmp_path_factory.mktemp("tiny_world"), seed=0)


@pytest.fixture(scope="session")
def smoke_overrides(tiny_world: Path) -> list[str]:
    """The overrides of a fast run on the tiny world (``SMOKE`` and its ``data.root``), for training and pretraining."""
    return [*SMOKE, f"data.root={tiny_world}"]


@pytest.fixture(scope="session")
def smoke_run(smoke_overrides: list[str], tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """``smoke_run(command, *overrides)``: the folder of a finished in-process ``train`` or ``pretrain`` run of
    ``smoke_overrides`` plus ``overrides``, in a fresh folder (the caller's fixture decides how long it is shared)."""

    def run(command: str, *overrides: str) -> Path:
        out = tmp_path_factory.mktemp(f"{command}_run")
        if command == "train":
            from samenav.train.config import compose_config
            from samenav.train.run import train

            train(compose_config("train", [*smoke_overrides, *overrides], out))
        elif command == "pretrain":
            from samenav.pretrain.config import compose_pretrain_config
            from samenav.pretrain.run import pretrain

            pretrain(compose_pretrain_config([*smoke_overrides, *overrides], out))
        else:
            raise ValueError(f"smoke_run: command must be train or pretrain, got {command!r}")
        return out

    return run


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Tiny models gain nothing from intra-op threads, and on a busy machine every op would wait for the pool
    (tests/models uses it for every test, tests/agent/test_rollout_syncs.py too)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
