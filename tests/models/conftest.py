"""Fixtures of the model tests: seeded tiny policies."""

from __future__ import annotations

from collections.abc import Callable, Iterator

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
def one_torch_thread() -> Iterator[None]:
    """Tiny models gain nothing from intra-op threads, and on a busy machine every op would wait for the pool."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
