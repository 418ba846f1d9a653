"""The MoE's static (sync-free) dispatch gives the sparse dispatch's outputs and gradients (issue 27).

``moe.static_dispatch`` picks, by device, between the sparse dispatch (experts on their own rows; the host reads
the row counts) and the static paths (per-sample batched matmuls, every expert on every row, masked sums in the
balance loss). These tests run both on the same inputs, dropout off, and compare at fp32 round-off.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch
from model_helpers import make_batch, run_step

import samenav.models.moe as moe
from samenav.models import RoutingInfo, SAMEPolicy
from samenav.models.moe import MoEFFN, MoELinear, balance_loss, static_dispatch

TOL = {"atol": 1e-6, "rtol": 1e-5}


def decide(logits: torch.Tensor, k: int, mask: torch.Tensor | None = None) -> RoutingInfo:
    probs = logits.softmax(-1)
    w, idx = probs.topk(k, dim=-1)
    return RoutingInfo(probs=probs, topk_idx=idx, topk_weight=w / w.sum(-1, keepdim=True), mask=mask)


def both_ways(monkeypatch: pytest.MonkeyPatch, run: Callable[[], dict[str, torch.Tensor]]) -> tuple[dict, dict]:
    """``run()`` with the sparse dispatch, then with the static one."""
    results = []
    for static in (False, True):
        monkeypatch.setattr(moe, "STATIC_DISPATCH", static)
        results.append(run())
    return results[0], results[1]


def assert_same(sparse: dict[str, torch.Tensor], static: dict[str, torch.Tensor]) -> None:
    assert sparse.keys() == static.keys()
    for name, value in sparse.items():
        torch.testing.assert_close(static[name], value, **TOL, msg=name)


def test_the_default_is_sparse_on_the_cpu_and_static_elsewhere(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(moe, "STATIC_DISPATCH", None)
    assert not static_dispatch(torch.zeros(1))
    assert static_dispatch(torch.zeros(1, device="meta"))
    monkeypatch.setattr(moe, "STATIC_DISPATCH", True)
    assert static_dispatch(torch.zeros(1))


def _grads(module: torch.nn.Module, out: torch.Tensor, *inputs: torch.Tensor) -> dict[str, torch.Tensor]:
    """The output and, after a fixed random projection of it is backpropagated, every gradient."""
    module.zero_grad(set_to_none=True)
    for t in inputs:
        t.grad = None
    probe = torch.randn(out.shape, generator=torch.Generator().manual_seed(5))
    (out * probe).sum().backward()
    found = {"out": out.detach().clone()}
    found.update({f"input{i}": t.grad.clone() for i, t in enumerate(inputs)})  # type: ignore[union-attr]
    found.update({n: p.grad.clone() for n, p in module.named_parameters()})  # type: ignore[union-attr]
    return found


@pytest.mark.parametrize("with_mask", [False, True])
def test_token_routed_expert_projection(monkeypatch: pytest.MonkeyPatch, with_mask: bool) -> None:
    torch.manual_seed(0)
    layer = MoELinear(12, 10, num_experts=6)
    torch.nn.init.normal_(layer.bias)
    x = torch.randn(3, 5, 12, requires_grad=True)
    logits = torch.randn(3, 5, 6, requires_grad=True)
    mask = (torch.arange(5) < torch.tensor([[5], [2], [0]])).reshape(-1) if with_mask else None

    def run() -> dict[str, torch.Tensor]:
        return _grads(layer, layer(x, decide(logits, 2, mask)), x, logits)

    sparse, static = both_ways(monkeypatch, run)
    assert_same(sparse, static)
    if with_mask:
        assert torch.equal(static["out"][2], torch.zeros(5, 10)), "masked rows are zeros"


@pytest.mark.parametrize("granularity", ["sample", "token"])
@pytest.mark.parametrize("num_experts", [3, 6])  # fewer / more experts than samples: the GEMM / gather mix
def test_expert_ffn(monkeypatch: pytest.MonkeyPatch, granularity: str, num_experts: int) -> None:
    torch.manual_seed(1)
    ffn = MoEFFN(8, 16, num_experts=num_experts, dropout=0.1, eps=1e-12).eval()  # eval: no dropout draws
    for p in ffn.norm.parameters():
        torch.nn.init.normal_(p)
    x = torch.randn(4, 5, 8, requires_grad=True)
    mask = torch.arange(5) < torch.tensor([[5], [3], [1], [4]])
    shape = (4, num_experts) if granularity == "sample" else (4, 5, num_experts)
    logits = torch.randn(shape, requires_grad=True)

    def run() -> dict[str, torch.Tensor]:
        route = decide(logits, 2, mask.reshape(-1) if granularity == "token" else None)
        return _grads(ffn, ffn(x, route, mask), x, logits)

    sparse, static = both_ways(monkeypatch, run)
    assert_same(sparse, static)
    assert torch.equal(static["out"][~mask], torch.zeros(int((~mask).sum()), 8)), "padding rows are zeros"


@pytest.mark.parametrize("real", [[5, 2, 0], [0, 0, 0]])
def test_balance_loss_over_masked_rows(monkeypatch: pytest.MonkeyPatch, real: list[int]) -> None:
    logits = torch.randn(15, 4, generator=torch.Generator().manual_seed(3), requires_grad=True)
    mask = (torch.arange(5) < torch.tensor(real)[:, None]).reshape(-1)

    def run() -> dict[str, torch.Tensor]:
        logits.grad = None
        loss = balance_loss(decide(logits, 2, mask))
        loss.backward()
        return {"loss": loss.detach(), "grad": logits.grad.clone()}  # type: ignore[union-attr]

    sparse, static = both_ways(monkeypatch, run)
    assert_same(sparse, static)


@pytest.mark.parametrize(("routing", "position"), [("multi", "query"), ("multi", "ffn"), ("token", "query"),
                                                   ("token", "kv"), ("token", "ffn")])
def test_a_policy_step_scores_and_gradients(monkeypatch: pytest.MonkeyPatch,
                                            tiny_policy: Callable[..., SAMEPolicy], routing: str,
                                            position: str) -> None:
    policy = tiny_policy(routing, position).eval()
    batch = make_batch(batch=3, num_objects=4)

    def run() -> dict[str, torch.Tensor]:
        policy.zero_grad(set_to_none=True)
        out, _ = run_step(policy, batch)
        finite = [t.where(t.isfinite(), 0.0) for t in (out.fused_logits, out.obj_logits)]  # type: ignore[union-attr]
        (sum(t.square().sum() for t in finite) + out.fuse_weight.sum() + out.balance_loss).backward()
        found = {"fused": finite[0].detach(), "objects": finite[1].detach(), "balance": out.balance_loss.detach()}
        found.update({n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None})
        return found

    sparse, static = both_ways(monkeypatch, run)
    assert_same(sparse, static)
