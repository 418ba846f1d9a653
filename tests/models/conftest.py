"""Fixtures of the model tests: seeded tiny policies."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch

from samenav.models import MoEConfig, SAMEPolicy, build_policy


@pytest.fixture
def tiny_policy() -> Callable[..., SAMEPolicy]:
    """``tiny_policy(routing, position, **moe)`` -> a seeded tiny SAMEPolicy."""

    def build(routing: str = "none", position: str = "query", seed: int = 0, **moe: object) -> SAMEPolicy:
        torch.manual_seed(seed)
        return build_policy("tiny", moe=MoEConfig(routing=routing, position=position, **moe))  # type: ignore[arg-type]

    return build


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread: None) -> None:
    """Every model test runs on one torch thread (the root conftest's ``one_torch_thread``)."""
