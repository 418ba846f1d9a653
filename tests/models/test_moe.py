"""The MoE block: router (softmax over experts, top-k, renormalised), dispatch/combine, balance loss, bad config."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from samenav.models import (
    POSITIONS,
    ROUTINGS,
    MoEConfig,
    MoEFFN,
    MoELinear,
    PositionSpec,
    Router,
    RoutingInfo,
    RoutingSpec,
    balance_loss,
)
from samenav.models.layers import FeedForward, Projection
from samenav.models.moe import balance_objective, combine_balance


def decision(probs: torch.Tensor, k: int, mask: torch.Tensor | None = None) -> RoutingInfo:
    w, idx = probs.topk(k, dim=-1)
    return RoutingInfo(probs=probs, topk_idx=idx, topk_weight=w / w.sum(-1, keepdim=True), mask=mask)


# -- router --------------------------------------------------------------------------------------------------------
def test_router_softmax_runs_over_experts_per_sample() -> None:
    torch.manual_seed(0)
    router = Router(hidden_size=16, num_experts=8, top_k=2)
    x = torch.randn(5, 16)
    route = router(x)
    assert torch.allclose(route.probs.sum(-1), torch.ones(5))
    alone = router(x[2:3])  # the SAME release normalised over the batch: a sample's probs depended on the others
    assert torch.allclose(alone.probs, route.probs[2:3])
    assert torch.equal(alone.topk_idx, route.topk_idx[2:3])


def test_router_topk_weights_are_renormalised_over_the_chosen_experts() -> None:
    torch.manual_seed(1)
    router = Router(hidden_size=16, num_experts=8, top_k=2)
    route = router(torch.randn(6, 16))
    expected_idx = route.probs.argsort(dim=-1, descending=True)[:, :2]
    assert torch.equal(route.topk_idx.sort(-1).values, expected_idx.sort(-1).values)
    chosen = route.probs.gather(1, route.topk_idx)
    assert torch.allclose(route.topk_weight, chosen / chosen.sum(-1, keepdim=True))
    assert torch.allclose(route.topk_weight.sum(-1), torch.ones(6))


# -- balance loss: L = N * sum_i F_i * D_i, F_i = share of the rows*k assignments, D_i = mean probability -----------
def test_balance_loss_is_one_for_a_perfectly_uniform_router() -> None:
    n, k = 8, 2
    probs = torch.full((16, n), 1.0 / n)
    idx = torch.arange(16 * k).reshape(16, k) % n  # every expert chosen equally often
    info = RoutingInfo(probs=probs, topk_idx=idx, topk_weight=torch.full((16, k), 0.5))
    assert balance_loss(info).item() == pytest.approx(1.0)


@pytest.mark.parametrize("k", [1, 2, 4])
def test_balance_loss_is_n_over_k_when_everything_goes_to_one_expert(k: int) -> None:
    n = 8
    probs = torch.zeros(10, n)
    probs[:, 0] = 1.0
    idx = torch.arange(k).expand(10, k)  # expert 0 (probability 1) and k - 1 others with probability 0
    info = RoutingInfo(probs=probs, topk_idx=idx, topk_weight=torch.full((10, k), 1.0 / k))
    # F_0 = 1/k, D_0 = 1, all other D_i = 0  ->  N * (1/k)
    assert balance_loss(info).item() == pytest.approx(n / k)


def test_balance_loss_ignores_padding_rows_and_only_d_carries_gradient() -> None:
    logits = torch.randn(6, 4, requires_grad=True)
    probs = logits.softmax(-1)
    mask = torch.tensor([True, True, True, False, False, False])
    full = balance_loss(decision(probs, 2, mask))
    real = balance_loss(decision(probs[:3], 2))
    assert torch.allclose(full, real)
    full.backward()
    assert logits.grad is not None and logits.grad[3:].abs().sum() == 0 and logits.grad[:3].abs().sum() > 0


def test_balance_loss_matches_the_formula_on_a_hand_made_case() -> None:
    probs = torch.tensor([[0.7, 0.2, 0.1], [0.1, 0.6, 0.3]])
    info = decision(probs, 1)  # choices: expert 0, expert 1
    fraction = torch.tensor([0.5, 0.5, 0.0])
    mean_prob = torch.tensor([0.4, 0.4, 0.2])
    assert balance_loss(info).item() == pytest.approx(3 * float((fraction * mean_prob).sum()))


# -- combining the routers of a step: lambda means the same for every routing ------------------------------------
def _router(seed: int, rows: int = 6, experts: int = 4, k: int = 2) -> RoutingInfo:
    g = torch.Generator().manual_seed(seed)
    return decision(torch.randn(rows, experts, generator=g).softmax(-1), k)


def test_mean_reduction_is_the_mean_of_the_hand_computed_router_losses() -> None:
    # two routers, top-1 over 3 experts; each loss by hand: N * sum_i F_i D_i
    a = decision(torch.tensor([[0.7, 0.2, 0.1], [0.1, 0.6, 0.3]]), 1)  # F = (1/2, 1/2, 0), D = (.4, .4, .2)
    b = decision(torch.tensor([[0.5, 0.3, 0.2], [0.6, 0.1, 0.3]]), 1)  # F = (1, 0, 0),     D = (.55, .2, .25)
    loss_a, loss_b = 3 * (0.5 * 0.4 + 0.5 * 0.4), 3 * 0.55
    assert combine_balance({"global": a, "local": b}).item() == pytest.approx((loss_a + loss_b) / 2)
    assert combine_balance({"global": a, "local": b}, "sum").item() == pytest.approx(loss_a + loss_b)


def test_the_same_per_router_balance_gives_the_same_loss_for_token_and_state_routing() -> None:
    layers = 4
    info = _router(0)
    state = {"global": info, "local": info}  # one router per branch
    token = {f"{branch}.{i}": info for branch in ("global", "local") for i in range(layers)}  # per layer and branch
    assert combine_balance(token).item() == pytest.approx(combine_balance(state).item())
    assert combine_balance(state).item() == pytest.approx(balance_loss(info).item())
    # the old sum weighed token routing `layers` times as much at the same lambda
    assert combine_balance(token, "sum").item() == pytest.approx(layers * combine_balance(state, "sum").item())


def test_sum_reduction_reproduces_the_old_sum_over_routers() -> None:
    routing = {"global": _router(1), "local": _router(2), "local.0": _router(3, rows=10)}
    old = sum((balance_loss(i) for i in routing.values()), torch.zeros(()))  # the policy's previous reduction
    assert torch.equal(combine_balance(routing, "sum"), old)


def _release_reference(logits: list[torch.Tensor], num_experts: int, top_k: int) -> torch.Tensor:
    """The SAME release's load balancing, restated: all routers' logits concatenated, softmax over experts, top-k
    one-hot (rows, k, E) averaged over rows, times the mean probability, summed, times E (no padding mask)."""
    cat = torch.cat(logits)
    probs = cat.softmax(-1)
    chosen = F.one_hot(probs.topk(top_k, dim=-1).indices, num_experts).float()
    return num_experts * (chosen.mean(0) * probs.mean(0).unsqueeze(0)).sum()


def test_release_reduction_is_the_release_pooled_loss_padding_included() -> None:
    g = torch.Generator().manual_seed(4)
    state_logits = [torch.randn(5, 8, generator=g) for _ in range(2)]
    token_logits = [torch.randn(5 * 7, 8, generator=g) for _ in range(4)]
    mask = torch.rand(5 * 7, generator=g) > 0.3  # padding: masked by mean / sum, pooled all the same by the release
    state = {n: decision(lg.softmax(-1), 2) for n, lg in zip(("global", "local"), state_logits, strict=True)}
    token = {f"b.{i}": decision(lg.softmax(-1), 2, mask) for i, lg in enumerate(token_logits)}
    for routing, logits in ((state, state_logits), (token, token_logits)):
        assert combine_balance(routing, "release").item() == pytest.approx(_release_reference(logits, 8, 2).item())
    uniform = decision(torch.full((4, 8), 1 / 8), 2)
    assert combine_balance({"global": uniform, "local": uniform}, "release").item() == pytest.approx(2.0)  # k


def test_release_objective_sums_steps_over_the_batch_once_per_dagger_rollout() -> None:
    step_mean = torch.tensor(1.5)
    assert balance_objective(step_mean, 6, 2, 8, "mean") is step_mean
    assert balance_objective(step_mean, 6, 2, 8, "sum") is step_mean
    # release: lambda * sum_t L_t / B for the teacher rollout and again for the sampled one
    assert balance_objective(step_mean, 6, 2, 8, "release").item() == pytest.approx(2 * (6 * 1.5) / 8)
    assert balance_objective(step_mean, 6, 1, 8, "release").item() == pytest.approx(6 * 1.5 / 8)


def test_unknown_balance_reduction_names_the_choices() -> None:
    with pytest.raises(ValueError, match=r"balance_reduction 'max'.*mean, sum, release"):
        MoEConfig(routing="multi", balance_reduction="max")
    with pytest.raises(ValueError, match="at least one router"):
        combine_balance({})


# -- dispatch / combine --------------------------------------------------------------------------------------------
def reference_linear(moe: MoELinear, x: torch.Tensor, idx: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """sum_j w_j * expert_{idx_j}(x), sample by sample."""
    out = []
    for b in range(x.shape[0]):
        out.append(sum(w[b, j] * F.linear(x[b], moe.weight[idx[b, j]], moe.bias[idx[b, j]])
                       for j in range(idx.shape[1])))
    return torch.stack(out)


def test_moe_linear_per_sample_routing_equals_the_weighted_sum_of_the_chosen_experts() -> None:
    torch.manual_seed(0)
    moe = MoELinear(12, 10, num_experts=6)
    torch.nn.init.normal_(moe.bias)
    x = torch.randn(4, 7, 12)
    route = decision(torch.randn(4, 6).softmax(-1), 2)
    assert torch.allclose(moe(x, route), reference_linear(moe, x, route.topk_idx, route.topk_weight), atol=1e-5)


def test_moe_linear_token_routing_sends_each_token_to_its_own_experts() -> None:
    torch.manual_seed(0)
    moe = MoELinear(12, 10, num_experts=6)
    x = torch.randn(3, 5, 12)
    route = decision(torch.randn(3, 5, 6).softmax(-1), 2)
    out = moe(x, route)
    for b in range(3):
        for t in range(5):
            want = sum(route.topk_weight[b, t, j] * moe.expert(int(route.topk_idx[b, t, j]), x[b, t])
                       for j in range(2))
            assert torch.allclose(out[b, t], want, atol=1e-5)


def test_moe_ffn_expert_is_a_whole_post_ln_ffn_and_padding_rows_are_skipped() -> None:
    torch.manual_seed(0)
    ffn = MoEFFN(8, 16, num_experts=4, dropout=0.0, eps=1e-12).eval()
    x = torch.randn(2, 5, 8)
    mask = torch.tensor([[True] * 5, [True, True, False, False, False]])
    route = decision(torch.randn(2, 4).softmax(-1), 2)
    out = ffn(x, route, mask)
    for b in range(2):
        for t in range(5):
            if not mask[b, t]:
                assert torch.equal(out[b, t], torch.zeros(8))
                continue
            want = sum(route.topk_weight[b, j] * ffn.expert(int(route.topk_idx[b, j]), x[b, t]) for j in range(2))
            assert torch.allclose(out[b, t], want, atol=1e-5)


def test_every_expert_tensor_gets_a_gradient_even_when_an_expert_was_not_chosen() -> None:
    moe = MoELinear(4, 4, num_experts=8)
    route = decision(torch.tensor([[0.5, 0.3, 0.2, 0, 0, 0, 0, 0]]), 2)
    moe(torch.randn(1, 3, 4), route).sum().backward()
    assert moe.weight.grad is not None
    assert moe.weight.grad[2:].abs().sum() == 0 and moe.weight.grad[:2].abs().sum() > 0


# -- bad config ----------------------------------------------------------------------------------------------------
def test_unknown_routing_fails_listing_the_valid_choices() -> None:
    with pytest.raises(ValueError) as err:
        MoEConfig(routing="expert_choice")
    assert "expert_choice" in str(err.value)
    assert all(choice in str(err.value) for choice in ROUTINGS)


def test_unknown_position_fails_listing_the_valid_choices() -> None:
    with pytest.raises(ValueError) as err:
        MoEConfig(routing="multi", position="output")
    assert all(choice in str(err.value) for choice in POSITIONS)


def test_unknown_moe_key_and_impossible_top_k_fail_clearly() -> None:
    with pytest.raises(ValueError, match="num_expert"):
        MoEConfig.from_any({"routing": "multi", "num_expert": 8})
    with pytest.raises(ValueError, match="top_k"):
        MoEConfig(routing="multi", num_experts=2, top_k=3)


# -- declarations ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("spec", "message"), [
    (dict(parts=("visual_median",)), "unknown routing feature parts \\['visual_median'\\]; valid: cls, visual_mean"),
    (dict(), "reads nothing"),
    (dict(granularity="token", parts=("cls",)), "'token' routing has no per-sample feature"),
    (dict(granularity="expert_choice"), "unknown routing granularity 'expert_choice'; valid: dense, sample, token"),
])
def test_a_bad_routing_declaration_fails_naming_what_is_wrong(spec: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RoutingSpec(**spec)


@pytest.mark.parametrize(("spec", "message"), [
    (dict(replaces=("output",), tokens="visual"), "replaces one or more of query, key, value, out, ffn"),
    (dict(replaces=(), tokens="visual"), "replaces one or more of"),
    (dict(replaces=("ffn",), tokens="ffn"), "unknown router tokens 'ffn'; valid: visual, text, ffn_input"),
])
def test_a_bad_position_declaration_fails_naming_what_is_wrong(spec: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PositionSpec(**spec)


def test_the_shipped_declarations_read_what_the_paper_says() -> None:
    assert ROUTINGS["multi"] == RoutingSpec(parts=("visual_mean", "cls"))  # W_m [visual mean; CLS]
    assert ROUTINGS["task"] == RoutingSpec(task=True)
    assert [n for n, s in ROUTINGS.items() if s.granularity != "sample"] == ["none", "token"]
    assert {n: (s.replaces, s.tokens) for n, s in POSITIONS.items()} == {
        "query": (("query",), "visual"), "kv": (("key", "value"), "text"), "ffn": (("ffn",), "ffn_input")}
    assert MoEConfig(routing="none", position="kv").experts == ()
    assert MoEConfig(routing="token", position="kv").experts == ("key", "value")


def test_dense_and_expert_blocks_take_the_same_call_and_only_experts_need_a_route() -> None:
    torch.manual_seed(0)
    x = torch.randn(2, 3, 8)
    route = decision(torch.rand(2, 4).softmax(-1), 2)
    dense, ffn = Projection(8, 8), FeedForward(8, 16, 0.0, 1e-12)
    assert torch.equal(dense(x, route), dense(x)) and torch.equal(ffn(x, route, None), ffn(x))
    assert not dense.routed and not ffn.routed and MoELinear.routed and MoEFFN.routed
    for experts in (MoELinear(8, 8, num_experts=4), MoEFFN(8, 16, num_experts=4, dropout=0.0, eps=1e-12)):
        assert experts(x, route).shape == x.shape
        with pytest.raises(RuntimeError, match="needs a routing decision"):
            experts(x, None)



@pytest.mark.parametrize("num_experts", [4, 7])  # E <= B * k mixes with one GEMM, larger E gathers the chosen k
def test_per_sample_expert_projection_has_exact_gradients(num_experts: int) -> None:
    from samenav.models.moe import _PerSampleExperts

    torch.manual_seed(0)
    x = torch.randn(3, 4, 5, dtype=torch.double, requires_grad=True)
    weight = torch.randn(num_experts, 6, 5, dtype=torch.double, requires_grad=True)
    bias = torch.randn(num_experts, 6, dtype=torch.double, requires_grad=True)
    idx = torch.tensor([[0, 2], [3, 0], [0, 2]])  # samples 0 and 2 share experts: their gradients add up
    w = torch.rand(3, 2, dtype=torch.double, requires_grad=True)
    assert torch.autograd.gradcheck(_PerSampleExperts.apply, (x, weight, bias, idx, w))


def test_per_sample_expert_projection_keeps_no_copy_of_the_expert_weights_for_backward() -> None:
    """Only the input and the decision are saved: a gathered (B, k, out, in) copy per layer and step would cost
    more memory than the layer's activations over an episode."""
    moe = MoELinear(64, 64, num_experts=8)
    params = {p.untyped_storage().data_ptr() for p in moe.parameters()}
    saved: list[int] = []

    def pack(t: torch.Tensor) -> torch.Tensor:
        if t.untyped_storage().data_ptr() not in params:
            saved.append(t.numel())
        return t

    x = torch.randn(16, 10, 64, requires_grad=True)
    route = decision(torch.randn(16, 8).softmax(-1), 2)
    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        moe(x, route)
    assert sum(saved) <= x.numel() + 16 * (2 + 2 + 8)  # x, the (B, k) indices and weights, their (B, E) scatter
