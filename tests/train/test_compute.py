"""``samenav.train.compute``: the run's matmul precision is applied (in-process and on every rank through the
``ComputeSettings`` callback), a wrong value is a clear config error, and glibc keeps freed memory for reuse."""

from __future__ import annotations

import platform
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from samenav.errors import ConfigError
from samenav.train.callbacks import ComputeSettings
from samenav.train.compute import configure, keep_freed_memory, matmul_precision


@pytest.fixture(autouse=True)
def _restore_precision() -> Iterator[None]:
    with matmul_precision(torch.get_float32_matmul_precision()):
        yield


def test_matmul_precision_block_restores_the_setting() -> None:
    before = torch.get_float32_matmul_precision()
    with matmul_precision("medium"):
        assert torch.get_float32_matmul_precision() == "medium"
    assert torch.get_float32_matmul_precision() == before


def test_configure_sets_the_fp32_matmul_precision() -> None:
    configure(matmul_precision="medium")
    assert torch.get_float32_matmul_precision() == "medium"
    configure()
    assert torch.get_float32_matmul_precision() == "highest"


def test_the_callback_applies_it_on_its_rank() -> None:
    ComputeSettings("medium").setup(trainer=None, pl_module=None, stage="fit")  # type: ignore[arg-type]
    assert torch.get_float32_matmul_precision() == "medium"


def test_unknown_precision_names_the_key_and_the_choices() -> None:
    with pytest.raises(ConfigError, match=r"matmul_precision: expected one of highest, high, medium, got 'bf16'"):
        configure(matmul_precision="bf16")


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt")
def test_glibc_keeps_freed_memory() -> None:
    assert keep_freed_memory() is True


def test_the_training_config_hands_the_precision_to_every_rank(tmp_path: Path) -> None:
    from hydra.utils import instantiate

    from samenav.train.config import compose_config

    cfg = compose_config("train", ["matmul_precision=medium"], tmp_path)
    callback = instantiate(cfg.callbacks.compute)
    assert isinstance(callback, ComputeSettings) and callback.matmul_precision == "medium"
    assert compose_config("eval", [], tmp_path).matmul_precision == "highest"
