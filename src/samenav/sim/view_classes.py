"""Reader of per-view class distributions, the targets of masked region classification (MRC).

Same layout as the view features (``{scan}_{vp}`` -> (36, C)): a generated world's file
(:mod:`samenav.world.writers.view_classes`) or the class probabilities of a real feature extractor. Each row must be
a distribution; a file that holds logits or percentages is refused with the key and the offending sum.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from samenav.sim.features import FeatureStore

SUM_TOLERANCE = 1e-3


class ViewClassStore(FeatureStore):
    """``store[scan, vp]`` -> read-only (36, C) float32 class distributions (rows checked to sum to 1)."""

    def __init__(self, path: str | Path, cache_size: int = 4096) -> None:
        super().__init__(path, dim=None, cache_size=cache_size)

    def _load(self, key: str) -> np.ndarray:
        probs = super()._load(key)
        sums = probs.sum(axis=1)
        bad = np.flatnonzero((np.abs(sums - 1.0) > SUM_TOLERANCE) | (probs.min(axis=1) < 0))
        if len(bad):
            raise ValueError(f"{self.path}: key '{key}' view {int(bad[0])} is not a class distribution (sum "
                             f"{float(sums[bad[0]]):.4g}); MRC targets must be probabilities, not logits")
        return probs

    @property
    def num_classes(self) -> int:
        return self.feature_dim

    @property
    def classes(self) -> list[str] | None:
        """Class names where the file lists them (``classes`` attribute)."""
        names = self.file.attrs.get("classes")
        return None if names is None else [n.decode() if isinstance(n, bytes) else str(n) for n in names]


__all__ = ["ViewClassStore"]
