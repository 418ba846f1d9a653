"""Inverted dropout whose mask costs a fraction of ``nn.Dropout``'s on the CPU.

Same scaling as ``nn.Dropout`` (kept elements are scaled by ``1 / (1 - p)``; identity in eval mode), but the mask
comes from 16 random bits per element, drawn as 64-bit words, instead of one ``bernoulli_`` draw per element: on
the CPU torch's generator costs about the same per draw whatever its width, so four elements per draw make the
mask about three times cheaper than ``bernoulli_`` or ``rand``. Dropout was a fifth of the tiny model's training
step in ``torch.profiler``. ``p`` is rounded to a multiple of 1/65536 (0.1 -> 0.1000061) and the scale uses the
rounded value, so the output stays unbiased. On other devices ``F.dropout`` (fused there) is used as it is.
It has no parameters, so state dicts are unchanged.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

_LANES = 65536  # values of one 16-bit lane


def keep_mask(x: Tensor, p: float) -> Tensor:
    """``x``-shaped mask in ``x``'s dtype: ``1 / (1 - p')`` with probability ``1 - p'``, else 0 (``p'`` = ``p``
    rounded to 1/65536)."""
    dropped = round(p * _LANES)
    n = x.numel()
    words = torch.empty((n + 3) // 4, dtype=torch.int64, device=x.device).random_(-(2**63), 2**63 - 1)
    lanes = words.view(torch.int16)[:n].view(x.shape)  # uniform over [-32768, 32767]
    mask = lanes.to(torch.float32).ge_(dropped - _LANES // 2).mul_(_LANES / (_LANES - dropped))
    return mask.to(x.dtype)  # compared in float32 (bf16 would round the threshold), then the input's dtype


def dropout(x: Tensor, p: float, training: bool = True) -> Tensor:
    """Functional form of :class:`Dropout`."""
    if not training or p == 0.0:
        return x
    if x.device.type != "cpu":
        return F.dropout(x, p, training=True)
    return x * keep_mask(x, p)


class Dropout(nn.Module):
    def __init__(self, p: float = 0.5) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = p

    def forward(self, x: Tensor) -> Tensor:
        return dropout(x, self.p, self.training)

    def extra_repr(self) -> str:
        return f"p={self.p}"
