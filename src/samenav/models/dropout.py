"""Inverted dropout with the mask drawn as ``rand >= p``.

Same distribution and scaling as ``nn.Dropout`` (kept elements are scaled by ``1 / (1 - p)``), but on the CPU
``torch.rand`` is about three times cheaper than the ``bernoulli_`` kernel ``nn.Dropout`` uses, and dropout was a
fifth of the tiny model's training step in ``torch.profiler``. It has no parameters, so state dicts
are unchanged.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class Dropout(nn.Module):
    def __init__(self, p: float = 0.5) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = p

    def forward(self, x: Tensor) -> Tensor:
        if not self.training or self.p == 0.0:
            return x
        return x * torch.rand_like(x).ge_(self.p).mul_(1.0 / (1.0 - self.p))

    def extra_repr(self) -> str:
        return f"p={self.p}"
