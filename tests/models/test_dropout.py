"""``models.dropout.Dropout`` behaves like ``nn.Dropout``: same keep rate and scaling, identity in eval mode; its
mask comes from 16 random bits per element, so ``p`` is rounded to 1/65536 and the scale uses the rounded rate."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from samenav.models.dropout import Dropout, keep_mask
from samenav.models.layers import MultiHeadAttention, _attention_weights


def test_keeps_one_minus_p_and_rescales() -> None:
    torch.manual_seed(0)
    drop = Dropout(0.4).train()
    x = torch.ones(200_000)
    y = drop(x)
    kept = y != 0
    p = round(0.4 * 65536) / 65536  # the rate the 16-bit mask realises
    assert abs(kept.float().mean().item() - (1 - p)) < 0.005
    assert torch.allclose(y[kept], torch.full_like(y[kept], 1 / (1 - p)))
    assert abs(y.mean().item() - 1.0) < 0.01  # unbiased, like inverted dropout


@pytest.mark.parametrize("p", [0.1, 0.4])
def test_mask_bits_are_uniform_over_odd_sizes(p: float) -> None:
    """Every lane of the 64-bit words is used (sizes that are not a multiple of four included)."""
    torch.manual_seed(2)
    mask = keep_mask(torch.empty(3, 33_331), p)
    assert mask.shape == (3, 33_331) and mask.dtype == torch.float32
    dropped = (mask == 0).float()
    assert abs(dropped.mean().item() - p) < 0.006
    for lane in range(4):  # element i comes from lane i % 4 of word i // 4
        assert abs(dropped.reshape(-1)[lane::4].mean().item() - p) < 0.012


def test_mask_takes_the_input_dtype() -> None:
    assert keep_mask(torch.empty(8, 8, dtype=torch.bfloat16), 0.1).dtype == torch.bfloat16


def test_eval_mode_and_p_zero_are_identity() -> None:
    x = torch.randn(4, 7)
    assert Dropout(0.3).eval()(x) is x
    assert Dropout(0.0).train()(x) is x


def test_gradient_flows_through_kept_elements_only() -> None:
    torch.manual_seed(1)
    x = torch.randn(64, 32, requires_grad=True)
    y = Dropout(0.5).train()(x)
    y.sum().backward()
    assert torch.equal(x.grad != 0, y != 0)
    assert torch.allclose(x.grad[y != 0], torch.full_like(x.grad[y != 0], 2.0))


def test_seeded_masks_repeat() -> None:
    x = torch.ones(1000)
    torch.manual_seed(3)
    a = Dropout(0.1).train()(x)
    torch.manual_seed(3)
    assert torch.equal(a, Dropout(0.1).train()(x))


def test_rejects_probability_outside_unit_interval() -> None:
    with pytest.raises(ValueError, match=r"dropout probability must be in \[0, 1\), got 1.0"):
        Dropout(1.0)


@pytest.mark.parametrize("additive", [False, True])
def test_explicit_attention_weights_match_sdpa(additive: bool) -> None:
    """The attention-dropout path computes the same softmax as ``scaled_dot_product_attention``, for key masks and
    for the graph-aware additive bias."""
    torch.manual_seed(4)
    q, k, v = torch.randn(2, 3, 5, 8), torch.randn(2, 3, 7, 8), torch.randn(2, 3, 7, 8)
    mask = torch.ones(2, 1, 1, 7, dtype=torch.bool)
    mask[0, ..., 5:] = False
    if additive:
        mask = torch.randn(2, 1, 5, 7).masked_fill(~mask, float("-inf"))
    expected = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    assert torch.allclose(_attention_weights(q, k, mask) @ v, expected, atol=1e-6)


def test_attention_dropout_drops_weights_in_training_only() -> None:
    torch.manual_seed(5)
    attn = MultiHeadAttention(16, 4, attn_dropout=0.5)
    x, mask = torch.randn(2, 6, 16), torch.ones(2, 1, 1, 6, dtype=torch.bool)
    reference = attn.eval()(x, x, mask)
    attn.train()
    assert not torch.allclose(attn(x, x, mask), reference)
    attn.attn_dropout = 0.0  # no attention dropout: the fused kernel, same numbers as evaluation
    assert torch.allclose(attn(x, x, mask), reference, atol=1e-6)
