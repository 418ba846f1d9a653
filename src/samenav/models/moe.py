"""Mixture of Experts for the cross-modal layers: router -> top-k -> dispatch -> combine.

SAME (paper §3) puts experts at one *position* of every cross-modal layer — the visual query ``W_q`` of the
visual->text cross-attention (``query``), the textual ``W_k`` and ``W_v`` (``kv``) or the visual FFN (``ffn``) — and
picks them with a router that reads a *routing feature* (``routing.py``). A position is one ``PositionSpec`` in
``POSITIONS``: the sub-modules of the layer it replaces with experts (``EXPERT_SLOTS``) and the tokens a token-wise
router reads there (``ROUTER_TOKENS``).

Two granularities share this module (``RoutingSpec.granularity``):

* **state-adaptive / task-wise routing** (``sample``: ``task``, ``text``, ``text_task``, ``multi``, ``multi_task``):
  one decision per sample per navigation step per branch; ``RoutingInfo.topk_idx`` is ``(B, k)`` and every layer of
  the branch reuses it;
* **token-wise routing** (``token``): each layer routes each token itself; ``topk_idx`` is ``(B, L, k)``.

Dense and expert sub-modules take the same call, ``module(x, route)`` (the FFN also ``mask``), as Mixtral's sparse
block is a drop-in for the MLP: the dense ones ignore ``route``; ``routed`` says whether the output depends on it.

Expert parameters are stored stacked, ``(E, ...)``, so indexing them always produces a gradient for the whole
tensor (zeros for the experts nobody chose): every parameter receives a gradient at every step and DDP with
``find_unused_parameters=False`` cannot deadlock (the SAME release skipped idle experts).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .dropout import Dropout
from .inputs import RoutingInfo
from .routing import ROUTINGS, RoutingSpec, routing_spec

# what a cross-modal layer (``layers.CrossModalLayer``) can replace with experts ...
EXPERT_SLOTS: dict[str, str] = {
    "query": "W_q of the visual->text cross-attention (projects the visual tokens)",
    "key": "W_k of the cross-attention (projects the text tokens)",
    "value": "W_v of the cross-attention (projects the text tokens)",
    "out": "W_o of the cross-attention (projects the attended visual tokens)",
    "ffn": "the visual FFN sub-layer, LayerNorm included",
}
# ... and the tokens its token-wise router can decide for
ROUTER_TOKENS: dict[str, str] = {
    "visual": "the layer's visual input tokens (the cross-attention queries)",
    "text": "the instruction tokens (the cross-attention keys and values)",
    "ffn_input": "the FFN's input tokens (after the self-attention)",
}


@dataclass(frozen=True)
class PositionSpec:
    """One ``moe.position``: the sub-modules of every cross-modal layer that become experts, and which tokens a
    token-wise router (``moe.routing=token``) routes there (one decision per token must fit every replaced slot)."""

    replaces: tuple[str, ...]  # EXPERT_SLOTS names
    tokens: str  # ROUTER_TOKENS name

    def __post_init__(self) -> None:
        unknown = [s for s in self.replaces if s not in EXPERT_SLOTS]
        if not self.replaces or unknown:
            raise ValueError(f"a MoE position replaces one or more of {', '.join(EXPERT_SLOTS)}; got {self.replaces}")
        if self.tokens not in ROUTER_TOKENS:
            raise ValueError(f"unknown router tokens {self.tokens!r}; valid: {', '.join(ROUTER_TOKENS)}")


POSITIONS: dict[str, PositionSpec] = {
    "query": PositionSpec(replaces=("query",), tokens="visual"),
    "kv": PositionSpec(replaces=("key", "value"), tokens="text"),
    "ffn": PositionSpec(replaces=("ffn",), tokens="ffn_input"),
}
BALANCE_REDUCTIONS: tuple[str, ...] = ("mean", "sum", "release")
INIT_STD = 0.02  # BERT's initializer_range
# how rows reach their experts (``static_dispatch``): None = by device; True / False force the static / sparse one
STATIC_DISPATCH: bool | None = None


def static_dispatch(x: Tensor) -> bool:
    """Whether the MoE sends rows to their experts with static shapes, never reading the device.

    The sparse dispatch (``dispatch``) runs each expert on its own rows only, but its row counts are data the host
    reads (``tolist``, ``nonzero``): on a GPU each read waits for every queued kernel, twice per MoE layer and step.
    The static paths read nothing: per-sample routing runs each of the k choices as one batched matmul of
    per-sample expert weights (``MoEFFN``), token routing runs every expert on every row and weighs the outputs
    (``dispatch_static``, ``MoELinear``), E / k times the sparse expert work. By default the CPU keeps the sparse
    dispatch, where a host read costs nothing and it is faster (``benchmarks/results/speed.md``) and draws the
    dropout masks it always drew (same seed, same numbers); other devices take the static paths.
    """
    return x.device.type != "cpu" if STATIC_DISPATCH is None else STATIC_DISPATCH


@dataclass(frozen=True)
class MoEConfig:
    """The ``moe`` config node: which routing feature, where the experts sit, how many, top-k.

    ``balance_coef`` (lambda of the total loss) is read by the trainer; it is kept here so the node round-trips.
    ``balance_reduction`` says how the routers of a step (and the steps of a rollout) combine into the one loss
    lambda multiplies (``combine_balance``, ``balance_objective``): ``mean`` makes lambda mean the same for every
    routing, ``release`` is the SAME release's form, ``sum`` the sum over routers of earlier samenav versions.
    """

    routing: str = "none"
    position: str = "query"
    num_experts: int = 8
    top_k: int = 2
    balance_coef: float = 0.8
    balance_reduction: str = "mean"

    def __post_init__(self) -> None:
        routing_spec(self.routing)
        if self.position not in POSITIONS:
            raise ValueError(f"unknown MoE position {self.position!r}; valid choices: {', '.join(POSITIONS)}")
        if self.balance_reduction not in BALANCE_REDUCTIONS:
            raise ValueError(f"unknown moe.balance_reduction {self.balance_reduction!r}; valid choices: "
                             f"{', '.join(BALANCE_REDUCTIONS)}")
        if self.enabled and not 1 <= self.top_k <= self.num_experts:
            raise ValueError(f"need 1 <= top_k <= num_experts, got top_k={self.top_k}, num_experts={self.num_experts}")

    @property
    def routing_spec(self) -> RoutingSpec:
        return ROUTINGS[self.routing]

    @property
    def position_spec(self) -> PositionSpec:
        return POSITIONS[self.position]

    @property
    def enabled(self) -> bool:
        return self.routing_spec.granularity != "dense"

    @property
    def token_wise(self) -> bool:
        return self.routing_spec.granularity == "token"

    @property
    def state_adaptive(self) -> bool:
        """One routing decision per sample per step per branch (a per-sample routing feature)."""
        return self.routing_spec.granularity == "sample"

    @property
    def experts(self) -> tuple[str, ...]:
        """The ``EXPERT_SLOTS`` every cross-modal layer fills with experts (none for a dense model)."""
        return self.position_spec.replaces if self.enabled else ()

    @classmethod
    def from_any(cls, cfg: MoEConfig | Mapping[str, Any] | None) -> MoEConfig:
        """Accept ``None`` (dense), a mapping / OmegaConf node (``cfg.moe``) or a ``MoEConfig``."""
        if cfg is None:
            return cls()
        if isinstance(cfg, MoEConfig):
            return cfg
        items = dict(cfg.items())
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(items) - valid)
        if unknown:
            raise ValueError(f"unknown moe keys {unknown}; valid keys: {', '.join(sorted(valid))}")
        return cls(**items)


class Router(nn.Module):
    """``P(x_r) = softmax(W x_r)`` over the experts (Eq. 1–2), then top-k, weights renormalised over the chosen k.

    The softmax runs per row over the expert axis (the SAME release normalised over the batch, so a sample's
    routing depended on the other samples).
    """

    def __init__(self, hidden_size: int, num_experts: int, top_k: int) -> None:
        super().__init__()
        self.num_experts = num_experts
        self.top_k = top_k
        self.gate = nn.Linear(hidden_size, num_experts, bias=False)

    def forward(self, features: Tensor, mask: Tensor | None = None) -> RoutingInfo:
        """``features`` (..., H) -> decision with ``probs`` (..., E) and ``topk_idx``/``topk_weight`` (..., k)."""
        probs = self.gate(features).float().softmax(dim=-1)
        weight, idx = probs.topk(self.top_k, dim=-1)
        weight = weight / weight.sum(dim=-1, keepdim=True)
        return RoutingInfo(probs=probs, topk_idx=idx, topk_weight=weight.to(features.dtype), mask=mask)


def balance_loss(info: RoutingInfo) -> Tensor:
    """Load-balancing loss of Eq. 7–9 in the Switch/Mixtral form ``L = N * sum_i F_i * D_i``.

    * ``F_i`` = fraction of routing *assignments* that go to expert ``i``: the number of decisions whose top-k
      contains ``i``, divided by ``rows * k``. Dividing by ``k`` makes ``sum_i F_i = 1`` for every k, so a perfectly
      uniform router gives exactly **1.0** (HF Mixtral's ``load_balancing_loss_func`` gives ``k`` there);
      everything routed to one expert gives ``N / k`` (``N`` for top-1).
    * ``D_i`` = mean router probability of expert ``i``; the gradient flows through ``D`` only.

    Rows with ``info.mask == False`` (padding tokens under token routing) are excluded.
    """
    num_experts = info.probs.shape[-1]
    top_k = info.topk_idx.shape[-1]
    probs = info.probs.reshape(-1, num_experts).float()
    idx = info.topk_idx.reshape(-1, top_k)
    chosen = torch.zeros_like(probs).scatter_(1, idx, 1.0)
    rows: Tensor | int = max(probs.shape[0], 1)  # no row at all: F = D = 0, so the loss is 0
    if info.mask is not None:  # masked sums rather than selecting the kept rows: no host read of how many there are
        keep = info.mask.reshape(-1, 1).to(probs.dtype)
        chosen, probs = chosen * keep, probs * keep
        rows = keep.sum().clamp_min(1.0)
    fraction = chosen.sum(dim=0) / (rows * top_k)  # F_i
    mean_prob = probs.sum(dim=0) / rows  # D_i
    return num_experts * (fraction * mean_prob).sum()


def combine_balance(routing: Mapping[str, RoutingInfo], reduction: str = "mean") -> Tensor:
    """The balance loss of one step from the decisions of every router used at it (``NavOutput.routing``).

    * ``mean``: the mean of ``balance_loss`` over the routers. State-adaptive routing has one router per branch
      (2), token routing one per layer and branch (2 x layers); the mean gives 1.0 at uniform routing for both, so a
      lambda weighs the same per-router balance equally whatever the routing.
    * ``sum``: the sum over routers (samenav before the ``mean`` default): 2 at uniform for state-adaptive routing,
      2 x layers for token routing.
    * ``release``: the SAME release's form: the rows of all routers pooled into one Switch loss (padding rows
      included: the release passes no mask) in HF Mixtral's scale, ``k`` at uniform: ``k * balance_loss(pooled)``.
    """
    if reduction not in BALANCE_REDUCTIONS:
        raise ValueError(f"unknown balance reduction {reduction!r}; valid choices: {', '.join(BALANCE_REDUCTIONS)}")
    infos = list(routing.values())
    if not infos:
        raise ValueError("combine_balance needs at least one router's decision (a dense model has no balance loss)")
    if reduction == "release":
        pooled = RoutingInfo(
            probs=torch.cat([i.probs.reshape(-1, i.probs.shape[-1]) for i in infos]),
            topk_idx=torch.cat([i.topk_idx.reshape(-1, i.topk_idx.shape[-1]) for i in infos]),
            topk_weight=torch.cat([i.topk_weight.reshape(-1, i.topk_weight.shape[-1]) for i in infos]),
        )
        return pooled.topk_idx.shape[-1] * balance_loss(pooled)
    losses = torch.stack([balance_loss(info) for info in infos])
    return losses.mean() if reduction == "mean" else losses.sum()


def balance_objective(step_mean: Tensor, num_steps: int, rollouts: int, batch_size: int, reduction: str) -> Tensor:
    """The term lambda multiplies, from the rollout's mean over its steps of ``combine_balance``.

    ``mean`` / ``sum``: that mean, once per training batch (both DAgger rollouts share one joint rollout).
    ``release``: as the SAME release weighs it: the sum over steps, divided by the batch size of one rollout, once
    per DAgger rollout (teacher and sampled each add ``lambda * sum_t L_t / B``, whatever their CE weights).
    """
    if reduction != "release":
        return step_mean
    return step_mean * (num_steps * rollouts / batch_size)


def _group_by_expert(idx: Tensor, weight: Tensor, num_experts: int) -> tuple[Tensor, Tensor, list[int]]:
    """Sort the (row, slot) assignments by expert: returns row ids, their weights and the count per expert."""
    top_k = idx.shape[-1]
    flat = idx.reshape(-1)
    order = torch.argsort(flat, stable=True)
    counts = torch.bincount(flat, minlength=num_experts).tolist()
    return order // top_k, weight.reshape(-1)[order], counts


def _mix(stack: Tensor, idx: Tensor, w: Tensor, dense: Tensor | None) -> Tensor:
    """``sum_j w[:, j] * stack[idx[:, j]]`` for a flattened expert stack ``(E, D)`` -> ``(B, D)``.

    ``dense`` (B, E) = the same weights scattered over all experts: then one GEMM reads the stack once (cheapest
    while E <= B * k); else a gather of the k chosen rows per sample and a batched matmul.
    """
    if dense is not None:
        return dense @ stack
    return torch.bmm(w.unsqueeze(1), stack[idx]).squeeze(1)


def _mix_backward(stack: Tensor, grad: Tensor, idx: Tensor, w: Tensor, dense: Tensor | None,
                  need_w: bool = True) -> tuple[Tensor, Tensor | None]:
    """Gradients of ``_mix`` w.r.t. the stack ``(E, D)`` and (if ``need_w``) the weights ``(B, k)``, given ``grad``
    (B, D)."""
    if dense is not None:
        return dense.t() @ grad, (grad @ stack.t()).gather(1, idx) if need_w else None
    per_choice = (w.unsqueeze(2) * grad.unsqueeze(1)).flatten(0, 1)  # (B * k, D)
    grad_stack = torch.zeros_like(stack).index_add_(0, idx.reshape(-1), per_choice)
    return grad_stack, torch.bmm(stack[idx], grad.unsqueeze(2)).squeeze(2) if need_w else None


class _PerSampleExperts(torch.autograd.Function):
    """``y[b] = x[b] (sum_j w[b, j] W[idx[b, j]])^T + sum_j w[b, j] c[idx[b, j]]`` with a lean backward.

    Autograd through a gather would keep a ``(B, k, out, in)`` copy of the chosen expert weights (and the mixed
    ``(B, out, in)`` matrix) alive for every layer and every navigation step of an episode — at paper size about
    110 MB per layer and step, more than the layer's activations. Here only ``x`` and the routing decision are
    saved; the mixed matrix is recomputed in backward (``B * min(E, B k) * out * in`` multiply-adds, small next to
    the projection itself, and bounded in E).
    """

    @staticmethod
    @torch.amp.custom_fwd(device_type="cuda")
    def forward(ctx: Any, x: Tensor, weight: Tensor, bias: Tensor, idx: Tensor, w: Tensor) -> Tensor:
        num_experts, out_f, in_f = weight.shape
        ctx.w_dtype = w.dtype
        w = w.to(weight.dtype)
        dense = None
        if num_experts <= idx.numel():
            dense = torch.zeros(idx.shape[0], num_experts, dtype=weight.dtype, device=weight.device)
            dense.scatter_(1, idx, w)
        ctx.save_for_backward(x, weight, bias, idx, w, dense)
        mixed = _mix(weight.reshape(num_experts, -1), idx, w, dense).view(-1, out_f, in_f).to(x.dtype)
        mixed_bias = _mix(bias, idx, w, dense).to(x.dtype)
        return torch.baddbmm(mixed_bias.unsqueeze(1), x, mixed.transpose(1, 2))

    @staticmethod
    @torch.amp.custom_bwd(device_type="cuda")
    def backward(ctx: Any, grad_out: Tensor) -> tuple[Tensor | None, ...]:
        x, weight, bias, idx, w, dense = ctx.saved_tensors
        num_experts, out_f, in_f = weight.shape
        stack = weight.reshape(num_experts, -1)
        grad_x = None
        if ctx.needs_input_grad[0]:
            mixed = _mix(stack, idx, w, dense).view(-1, out_f, in_f).to(grad_out.dtype)
            grad_x = torch.bmm(grad_out, mixed)
        grad_mixed = torch.bmm(grad_out.transpose(1, 2), x.to(grad_out.dtype)).flatten(1).to(weight.dtype)
        need_w = ctx.needs_input_grad[4]
        grad_weight, grad_w = _mix_backward(stack, grad_mixed, idx, w, dense, need_w)
        grad_bias, grad_w_bias = _mix_backward(bias, grad_out.sum(dim=1).to(bias.dtype), idx, w, dense, need_w)
        grad_route = (grad_w + grad_w_bias).to(ctx.w_dtype) if grad_w is not None and grad_w_bias is not None else None
        return grad_x, grad_weight.view_as(weight), grad_bias, None, grad_route


class MoELinear(nn.Module):
    """``E`` experts ``Linear(in, out)`` replacing one projection (``W_q``, ``W_k`` / ``W_v``, ``W_o``).

    Per-sample routing: because an expert is linear, ``sum_k w_k (W_k x + b_k) = (sum_k w_k W_k) x + sum_k w_k b_k``;
    we mix the k chosen weights of each sample into one ``(B, out, in)`` matrix and run a single batched matmul
    (``_PerSampleExperts``). The cost is the dense projection plus the mix — one ``(B x E) (E x in*out)`` GEMM while
    ``E <= B k``, else a gather of the k chosen — so it stays bounded as ``E`` grows.
    Token routing groups rows by expert instead (Mixtral style), or, with the static dispatch
    (``static_dispatch``), runs all experts as one GEMM and weighs their outputs per row.
    """

    routed = True

    def __init__(self, in_features: int, out_features: int, num_experts: int) -> None:
        super().__init__()
        self.in_features, self.out_features, self.num_experts = in_features, out_features, num_experts
        self.weight = nn.Parameter(torch.empty(num_experts, out_features, in_features))
        self.bias = nn.Parameter(torch.empty(num_experts, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        nn.init.normal_(self.weight, std=INIT_STD)
        nn.init.zeros_(self.bias)

    def expert(self, e: int, x: Tensor) -> Tensor:
        """Expert ``e`` alone on rows ``x`` (..., in)."""
        return F.linear(x, self.weight[e], self.bias[e])

    def forward(self, x: Tensor, route: RoutingInfo | None) -> Tensor:
        """``x`` (B, L, in); ``route.topk_idx`` (B, k) per sample or (B, L, k) per token."""
        route = _needed(route)
        if route.topk_idx.dim() == x.dim():
            return self._forward_tokens(x, route)
        out = _PerSampleExperts.apply(x, self.weight, self.bias, route.topk_idx, route.topk_weight)
        return out  # type: ignore[no-any-return]

    def _forward_tokens(self, x: Tensor, route: RoutingInfo) -> Tensor:
        rows = x.reshape(-1, self.in_features)
        idx = route.topk_idx.reshape(-1, route.topk_idx.shape[-1])
        w = route.topk_weight.reshape(idx.shape).to(x.dtype)
        if static_dispatch(rows):
            every = F.linear(rows, self.weight.flatten(0, 1), self.bias.flatten())  # (R, E * out): all experts
            mix = expert_weights(idx, w, self.num_experts, _row_mask(route)).unsqueeze(1)  # (R, 1, E)
            out = torch.bmm(mix, every.view(rows.shape[0], self.num_experts, self.out_features)).squeeze(1)
        else:
            out = dispatch(rows, idx, w, self.num_experts, self.out_features, self.expert, _row_mask(route))
        return out.view(*x.shape[:-1], self.out_features)


class MoEFFN(nn.Module):
    """``E`` experts, each a whole post-LN FFN sub-layer ``LN(x + W2 act(W1 x))`` of the visual stream.

    Each expert owns its LayerNorm, as in the SAME release, so SAME checkpoints map one-to-one and a dense FFN
    upcycles exactly (the renormalised top-k weights sum to 1). Rows are grouped by expert and each expert runs
    once on its rows: ``k`` times the dense FFN work whatever ``E`` is. Padding rows (``mask``) are skipped (zeros).
    With the static dispatch (``static_dispatch``) per-sample routing runs each of the k choices over all tokens
    (``_forward_samples``) and token routing every expert over every row (``dispatch_static``).
    """

    routed = True

    def __init__(self, hidden_size: int, ffn_size: int, num_experts: int, dropout: float, eps: float) -> None:
        super().__init__()
        self.hidden_size, self.num_experts, self.eps = hidden_size, num_experts, eps
        self.fc1 = MoELinear(hidden_size, ffn_size, num_experts)
        self.fc2 = MoELinear(ffn_size, hidden_size, num_experts)
        self.norm = ExpertLayerNorm(hidden_size, num_experts, eps)
        self.dropout = Dropout(dropout)

    def expert(self, e: int, x: Tensor) -> Tensor:
        h = self.fc2.expert(e, F.gelu(self.fc1.expert(e, x)))
        return self.norm.expert(e, x + self.dropout(h))

    def forward(self, x: Tensor, route: RoutingInfo | None, mask: Tensor | None = None) -> Tensor:
        """``x`` (B, L, H); per-sample ``route`` (B, k) applies to all of a sample's tokens; ``mask`` (B, L)."""
        route = _needed(route)
        idx, w = route.topk_idx, route.topk_weight
        static = static_dispatch(x)
        if idx.dim() == 2 and static:
            return self._forward_samples(x, idx, w.to(x.dtype), mask)
        if idx.dim() == 2:  # per sample -> every token inherits its sample's experts
            idx = idx.unsqueeze(1).expand(-1, x.shape[1], -1)
            w = w.unsqueeze(1).expand(-1, x.shape[1], -1)
        else:
            mask = route.mask if route.mask is not None else mask
        k = idx.shape[-1]
        row_mask = None if mask is None else mask.reshape(-1)
        args = (x.reshape(-1, self.hidden_size), idx.reshape(-1, k), w.reshape(-1, k).to(x.dtype), self.num_experts)
        if static:
            return dispatch_static(*args, self.expert, row_mask).view_as(x)
        return dispatch(*args, self.hidden_size, self.expert, row_mask).view_as(x)

    def _forward_samples(self, x: Tensor, idx: Tensor, w: Tensor, mask: Tensor | None) -> Tensor:
        """Per-sample routing with static shapes: for each of the k choices, every sample's tokens (B, L, H) go
        through the expert it chose, the projections as batched matmuls of per-sample weights (``_PerSampleExperts``
        with one expert of weight 1 per sample). Padding tokens (``mask``) come out as zeros, as in ``dispatch``."""
        one = w.new_ones(idx.shape[0], 1)
        out = None
        for j in range(idx.shape[1]):
            chosen = idx[:, j : j + 1]
            h = F.gelu(_PerSampleExperts.apply(x, self.fc1.weight, self.fc1.bias, chosen, one))
            h = _PerSampleExperts.apply(h, self.fc2.weight, self.fc2.bias, chosen, one)
            y = self.norm.per_sample(chosen.squeeze(1), x + self.dropout(h)) * w[:, j, None, None]
            out = y if out is None else out + y
        assert out is not None  # top_k >= 1 (MoEConfig)
        return out if mask is None else out.masked_fill(~mask.unsqueeze(-1), 0.0)


class ExpertLayerNorm(nn.Module):
    """One LayerNorm per expert, stacked ``(E, H)``."""

    def __init__(self, hidden_size: int, num_experts: int, eps: float) -> None:
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(num_experts, hidden_size))
        self.bias = nn.Parameter(torch.zeros(num_experts, hidden_size))

    def expert(self, e: int, x: Tensor) -> Tensor:
        return F.layer_norm(x, x.shape[-1:], self.weight[e], self.bias[e], self.eps)

    def per_sample(self, experts: Tensor, x: Tensor) -> Tensor:
        """Sample ``b``'s tokens ``x[b]`` (B, L, H) through expert ``experts[b]``'s LayerNorm."""
        scale, shift = self.weight.index_select(0, experts), self.bias.index_select(0, experts)
        return F.layer_norm(x, x.shape[-1:], None, None, self.eps) * scale.unsqueeze(1) + shift.unsqueeze(1)


def _needed(route: RoutingInfo | None) -> RoutingInfo:
    if route is None:
        raise RuntimeError("an MoE module needs a routing decision: its position's router has not run before it")
    return route


def _row_mask(route: RoutingInfo) -> Tensor | None:
    return None if route.mask is None else route.mask.reshape(-1)


def dispatch(
    rows: Tensor,
    idx: Tensor,
    weight: Tensor,
    num_experts: int,
    out_features: int,
    expert_fn: Any,
    row_mask: Tensor | None = None,
) -> Tensor:
    """Send each row to its k experts and combine: ``out[r] = sum_j weight[r, j] * expert_fn(idx[r, j], rows[r])``.

    Rows where ``row_mask`` is False get zeros and cost nothing. The loop runs over experts that received rows
    (at most ``E`` small Python iterations); each expert processes all its rows in one call.
    """
    out = rows.new_zeros(rows.shape[0], out_features)
    if row_mask is not None:
        keep = row_mask.nonzero().squeeze(1)
        rows_kept, idx, weight = rows[keep], idx[keep], weight[keep]
    else:
        keep, rows_kept = None, rows
    row_ids, row_weight, counts = _group_by_expert(idx, weight, num_experts)
    start = 0
    for e, n in enumerate(counts):
        if n == 0:
            continue
        sel = row_ids[start : start + n]
        y = expert_fn(e, rows_kept[sel]) * row_weight[start : start + n, None]
        target = sel if keep is None else keep[sel]
        out.index_add_(0, target, y)
        start += n
    return out


def expert_weights(idx: Tensor, weight: Tensor, num_experts: int, row_mask: Tensor | None = None) -> Tensor:
    """(rows, k) decisions -> (rows, E): each row's weight on every expert, 0 where not chosen or masked."""
    dense = torch.zeros(idx.shape[0], num_experts, dtype=weight.dtype, device=weight.device).scatter_add(1, idx, weight)
    return dense if row_mask is None else dense.masked_fill(~row_mask.unsqueeze(1), 0.0)


def dispatch_static(
    rows: Tensor,
    idx: Tensor,
    weight: Tensor,
    num_experts: int,
    expert_fn: Any,
    row_mask: Tensor | None = None,
) -> Tensor:
    """``dispatch``'s result with static shapes: every expert runs on every row and its output is weighed by the
    row's weight on it (``expert_weights``: 0 where not chosen, and on masked rows), so nothing waits for the device;
    E / k times the expert work of ``dispatch``. The outputs are summed in expert order, as ``dispatch`` adds them."""
    mix = expert_weights(idx, weight, num_experts, row_mask)
    out = None
    for e in range(num_experts):
        y = expert_fn(e, rows) * mix[:, e, None]
        out = y if out is None else out + y
    assert out is not None  # num_experts >= 1
    return out


def expert_parameters(module: nn.Module) -> list[tuple[str, nn.Parameter]]:
    """Every stacked expert tensor ``(E, ...)`` under ``module``, by qualified name (parameter counts, upcycling)."""
    found = []
    for name, sub in module.named_modules():
        if isinstance(sub, MoELinear | ExpertLayerNorm):
            found.extend((f"{name}.{pname}" if name else pname, p) for pname, p in sub.named_parameters(recurse=False))
    return found


__all__ = [
    "BALANCE_REDUCTIONS",
    "EXPERT_SLOTS",
    "POSITIONS",
    "ROUTER_TOKENS",
    "ExpertLayerNorm",
    "MoEConfig",
    "MoEFFN",
    "MoELinear",
    "PositionSpec",
    "Router",
    "balance_loss",
    "balance_objective",
    "combine_balance",
    "dispatch",
    "dispatch_static",
    "expert_parameters",
    "expert_weights",
    "static_dispatch",
]
