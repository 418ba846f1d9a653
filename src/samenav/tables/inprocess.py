"""Run one training job inside the calling process (``reproduce launcher=inprocess``).

Composes the config exactly as ``python -m samenav.train <overrides>`` would (``samenav.train.config.compose_config``)
and calls the trainer, so a sweep of tiny ``smoke`` rows skips an interpreter start and the torch / Lightning
imports per row. A subprocess (the default launcher) isolates crashes and leaks better; use this for short rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any


def train_inprocess(overrides: Sequence[str], run_dir: Path) -> dict[str, Any]:
    """Train one row in ``run_dir`` (a ``hydra.run.dir=`` in ``overrides`` is replaced); returns its metrics.json."""
    from samenav.train.config import compose_config
    from samenav.train.run import train

    kept = [o for o in overrides if not o.startswith("hydra.run.dir=")]
    cfg = compose_config("train", [*kept, f"hydra.run.dir={run_dir}"], output_dir=run_dir)
    return train(cfg)
