"""``models.dropout.Dropout`` behaves like ``nn.Dropout``: same keep rate and scaling, identity in eval mode."""

from __future__ import annotations

import pytest
import torch

from samenav.models.dropout import Dropout


def test_keeps_one_minus_p_and_rescales() -> None:
    torch.manual_seed(0)
    drop = Dropout(0.4).train()
    x = torch.ones(200_000)
    y = drop(x)
    kept = y != 0
    assert abs(kept.float().mean().item() - 0.6) < 0.005
    assert torch.allclose(y[kept], torch.full_like(y[kept], 1 / 0.6))
    assert abs(y.mean().item() - 1.0) < 0.01  # unbiased, like inverted dropout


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


def test_rejects_probability_outside_unit_interval() -> None:
    with pytest.raises(ValueError, match=r"dropout probability must be in \[0, 1\), got 1.0"):
        Dropout(1.0)
