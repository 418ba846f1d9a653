"""Shared pytest fixtures.

``tiny_world`` generates the procedural ``tiny`` world once per test session (a few seconds) so that every
reader, environment and training test runs on the real on-disk formats instead of mocks.
"""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Root of a generated ``tiny`` world (seed 0), laid out like ``samenav.data.layout.DataLayout``."""
    from samenav.world import generate

    return generate("tiny", tmp_path_factory.mktemp("tiny_world"), seed=0)
