"""Input masking of the proxy tasks: BERT's rule for the instruction (MLM), view masking for MRC.

Both follow DUET's pretraining: each real word piece is picked with probability ``rate`` (never [CLS], [SEP] or
padding, which DUET may pick); a picked piece becomes [MASK] 80% of the time, a random word piece 10%, itself
10%, and is a label in every case. Views are picked with ``rate`` and their image features zeroed. A sequence
(panorama) with something to pick always gets at least one pick, so no sample of a batch is without a target.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from samenav.agent.expert import IGNORE_INDEX

MASK_ID = 103  # bert-base-uncased [MASK]
RANDOM_TOKENS = (1996, 29611)  # DUET's range of replacement word pieces in bert-base-uncased (no special, unused)


def _ensure_one(picked: np.ndarray, allowed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Pick one allowed position in every row that has one allowed position but no pick."""
    for b in np.flatnonzero(~picked.any(axis=1) & allowed.any(axis=1)):
        picked[b, rng.choice(np.flatnonzero(allowed[b]))] = True
    return picked


def mask_tokens(ids: Tensor, mask: Tensor, rate: float, rng: np.random.Generator, *, vocab_size: int,
                special: tuple[int, ...] = (101, 102), mask_id: int = MASK_ID,
                random_tokens: tuple[int, int] = RANDOM_TOKENS) -> tuple[Tensor, Tensor]:  # fmt: skip
    """BERT masking of ``ids`` (B, T) where ``mask`` is True. Returns (masked ids, labels: original id at picked
    positions, ``IGNORE_INDEX`` elsewhere)."""
    if not 0.0 < rate < 1.0:
        raise ValueError(f"mlm mask rate must be in (0, 1), got {rate}")
    np_ids = ids.cpu().numpy()
    allowed = mask.cpu().numpy() & ~np.isin(np_ids, special)
    picked = _ensure_one((rng.random(np_ids.shape) < rate) & allowed, allowed, rng)
    draw = rng.random(np_ids.shape)
    out = np_ids.copy()
    out[picked & (draw < 0.8)] = mask_id
    swap = picked & (draw >= 0.8) & (draw < 0.9)
    low, high = random_tokens[0], min(random_tokens[1], vocab_size)
    out[swap] = rng.integers(low, high, size=int(swap.sum()))
    labels = np.where(picked, np_ids, IGNORE_INDEX)
    return torch.from_numpy(out).to(ids.device), torch.from_numpy(labels).to(ids.device)


def mask_views(view_mask: Tensor, rate: float, rng: np.random.Generator) -> Tensor:
    """(B, V) bool: the real views picked for MRC (at least one per panorama)."""
    if not 0.0 < rate < 1.0:
        raise ValueError(f"mrc mask rate must be in (0, 1), got {rate}")
    allowed = view_mask.cpu().numpy()
    picked = _ensure_one((rng.random(allowed.shape) < rate) & allowed, allowed, rng)
    return torch.from_numpy(picked).to(view_mask.device)


__all__ = ["MASK_ID", "RANDOM_TOKENS", "mask_tokens", "mask_views"]
