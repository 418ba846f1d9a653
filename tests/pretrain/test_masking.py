"""MLM and MRC input masking: rates, BERT's 80/10/10 rule, ignored positions, at least one target per sample."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from samenav.agent.expert import IGNORE_INDEX
from samenav.data.tokenizer import default_tokenizer
from samenav.pretrain.masking import MASK_ID, RANDOM_TOKENS, mask_tokens, mask_views


def test_constants_are_the_tokenizers():
    tok = default_tokenizer()
    assert tok.vocab["[MASK]"] == MASK_ID
    words = {i for t, i in tok.vocab.items() if not (t.startswith("[") and t.endswith("]"))}
    assert set(range(*RANDOM_TOKENS)) <= words  # replacements are word pieces, never special or unused ids


def _batch(b: int = 400, t: int = 40) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(0)
    lengths = rng.integers(5, t + 1, size=b)
    ids = torch.from_numpy(rng.integers(*RANDOM_TOKENS, size=(b, t)))
    mask = torch.arange(t)[None, :] < torch.from_numpy(lengths)[:, None]
    ids[~mask] = 0
    ids[:, 0] = 101
    ids[torch.arange(b), torch.from_numpy(lengths) - 1] = 102
    return ids, mask


def test_mlm_rate_rule_and_ignored_positions():
    ids, mask = _batch()
    out, labels = mask_tokens(ids, mask, 0.15, np.random.default_rng(1), vocab_size=30522)
    picked = labels != IGNORE_INDEX
    maskable = mask & (ids != 101) & (ids != 102)
    assert not (picked & ~maskable).any()  # never [CLS], [SEP] or padding
    assert (labels[picked] == ids[picked]).all()  # the label is the original word piece
    assert (out[~picked] == ids[~picked]).all()  # nothing else changes
    rate = picked.sum().item() / maskable.sum().item()
    assert 0.14 < rate < 0.17  # 15% (plus the one forced pick of a short sequence that drew none)
    swapped = picked & (out != MASK_ID) & (out != ids)
    assert ((out[swapped] >= RANDOM_TOKENS[0]) & (out[swapped] < RANDOM_TOKENS[1])).all()
    masked = (out[picked] == MASK_ID).float().mean().item()
    kept = (out[picked] == ids[picked]).float().mean().item()
    assert 0.77 < masked < 0.83 and 0.08 < kept < 0.12  # 80% [MASK], 10% random (the rest), 10% kept
    assert picked.any(dim=1).all()  # every instruction has a target


def test_mlm_rejects_a_bad_rate():
    ids, mask = _batch(2, 8)
    with pytest.raises(ValueError, match="mlm mask rate"):
        mask_tokens(ids, mask, 1.5, np.random.default_rng(0), vocab_size=30522)


def test_view_masking_rate_and_padding():
    view_mask = torch.ones(500, 36, dtype=torch.bool)
    view_mask[:, 30:] = False  # padded views are never picked
    picked = mask_views(view_mask, 0.15, np.random.default_rng(2))
    assert not picked[:, 30:].any()
    assert picked.any(dim=1).all()
    assert 0.14 < picked.float().sum().item() / (500 * 30) < 0.17
