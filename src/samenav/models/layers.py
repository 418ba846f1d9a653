"""Transformer blocks of the DUET backbone, with a pluggable MoE position in the cross-modal layers.

* ``TextLayer``: a BERT layer (post-LN self-attention + GELU FFN), so BERT / MiniLM weights load unchanged.
* ``PanoLayer``: the panorama encoder's pre-LN layer (DUET builds it from a DETR-style encoder, pre-norm).
* ``CrossModalLayer``: visual tokens attend to the text (which is not updated), then to each other (optionally
  with an additive graph bias: the global branch's graph-aware self-attention), then an FFN. Its ``moe.position``
  (``moe.POSITIONS``) names the sub-modules that are experts; every sub-module is called ``module(x, route)``
  whether dense or MoE, so the layer has no branch on the position.

Masks are bool, ``True`` = real token (or additive float masks: the graph-aware bias). Attention runs through
``scaled_dot_product_attention`` (its fused CPU kernel), except with attention dropout in training: SDPA then takes
its unfused path and draws the dropout mask with ``bernoulli_``; the same explicit softmax with :mod:`.dropout`'s
cheaper mask is a quarter faster per attention (forward + backward) at DUET's sizes.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .dropout import Dropout, dropout
from .inputs import RoutingInfo
from .moe import MoEConfig, MoEFFN, MoELinear, Router


def key_mask(mask: Tensor) -> Tensor:
    """(B, S) bool -> (B, 1, 1, S), broadcast over heads and queries."""
    return mask[:, None, None, :]


def biased_key_mask(mask: Tensor, bias: Tensor) -> Tensor:
    """Additive float mask: ``bias`` (B, L, S) on real keys, ``-inf`` on padding -> (B, 1, L, S)."""
    return bias.unsqueeze(1).masked_fill(~key_mask(mask), float("-inf"))


class Projection(nn.Linear):
    """A dense ``Linear`` called like ``MoELinear``, ``(x, route)``; it ignores the routing decision."""

    routed = False

    def forward(self, x: Tensor, route: RoutingInfo | None = None) -> Tensor:
        return super().forward(x)


def _attention_weights(q: Tensor, k: Tensor, attn_mask: Tensor) -> Tensor:
    """``softmax(q k^T / sqrt(d) + mask)``, the weights SDPA's unfused path computes (bool mask: False -> -inf)."""
    scores = (q * q.shape[-1] ** -0.5) @ k.transpose(-2, -1)
    bool_mask = attn_mask.dtype == torch.bool
    scores = scores.masked_fill(~attn_mask, float("-inf")) if bool_mask else scores + attn_mask
    return scores.softmax(dim=-1)


class MultiHeadAttention(nn.Module):
    """``W_o softmax(q k^T / sqrt(d) + mask) v`` with ``q = W_q x``, ``k = W_k c``, ``v = W_v c``.

    The four projections are given (dense ``Projection`` or ``MoELinear`` experts, built in this order) or dense.
    """

    def __init__(
        self,
        hidden_size: int,
        num_heads: int,
        attn_dropout: float,
        query: nn.Module | None = None,
        key: nn.Module | None = None,
        value: nn.Module | None = None,
        out: nn.Module | None = None,
    ) -> None:
        super().__init__()
        if hidden_size % num_heads:
            raise ValueError(f"hidden size {hidden_size} is not a multiple of the number of heads {num_heads}")
        self.num_heads, self.attn_dropout = num_heads, attn_dropout
        self.query = query if query is not None else Projection(hidden_size, hidden_size)
        self.key = key if key is not None else Projection(hidden_size, hidden_size)
        self.value = value if value is not None else Projection(hidden_size, hidden_size)
        self.out = out if out is not None else Projection(hidden_size, hidden_size)
        # text keys / values can be cached across the steps of an episode only while they ignore the routing
        self.routed_context = bool(self.key.routed or self.value.routed)

    def _heads(self, x: Tensor) -> Tensor:
        b, n, h = x.shape
        return x.view(b, n, self.num_heads, h // self.num_heads).transpose(1, 2)

    def forward(self, x: Tensor, context: Tensor, attn_mask: Tensor, route: RoutingInfo | None = None,
                cache: dict | None = None) -> Tensor:
        q = self._heads(self.query(x, route))
        k, v = self._context(context, route, cache)
        if self.training and self.attn_dropout > 0:
            y = dropout(_attention_weights(q, k, attn_mask), self.attn_dropout) @ v
        else:
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        return self.out(y.transpose(1, 2).reshape(x.shape), route)

    def _context(self, context: Tensor, route: RoutingInfo | None, cache: dict | None) -> tuple[Tensor, Tensor]:
        """K and V heads of ``context``. With a ``cache`` (``TextState.cache``) and dense ``W_k`` / ``W_v`` they are
        computed once per episode, not at every navigation step: the text does not change during an episode."""
        if cache is None or self.routed_context:
            return self._heads(self.key(context, route)), self._heads(self.value(context, route))
        slot = (id(self), torch.is_grad_enabled())
        hit = cache.get(slot)
        if hit is None or hit[0] is not context:
            hit = cache[slot] = (context, self._heads(self.key(context)), self._heads(self.value(context)))
        return hit[1], hit[2]


class AttentionBlock(nn.Module):
    """BERT's post-LN attention sub-layer: ``LN(x + Dropout(MHA(x, context)))``."""

    def __init__(self, attn: MultiHeadAttention, hidden_size: int, dropout: float, eps: float) -> None:
        super().__init__()
        self.attn = attn
        self.dropout = Dropout(dropout)
        self.norm = nn.LayerNorm(hidden_size, eps=eps)

    def forward(self, x: Tensor, context: Tensor, attn_mask: Tensor, route: RoutingInfo | None = None,
                cache: dict | None = None) -> Tensor:
        return self.norm(x + self.dropout(self.attn(x, context, attn_mask, route, cache)))


class FeedForward(nn.Module):
    """BERT's post-LN FFN sub-layer: ``LN(x + Dropout(W2 GELU(W1 x)))``; called like ``MoEFFN``, it ignores
    ``route`` and ``mask``."""

    routed = False

    def __init__(self, hidden_size: int, ffn_size: int, dropout: float, eps: float) -> None:
        super().__init__()
        self.fc1 = nn.Linear(hidden_size, ffn_size)
        self.fc2 = nn.Linear(ffn_size, hidden_size)
        self.dropout = Dropout(dropout)
        self.norm = nn.LayerNorm(hidden_size, eps=eps)

    def forward(self, x: Tensor, route: RoutingInfo | None = None, mask: Tensor | None = None) -> Tensor:
        return self.norm(x + self.dropout(self.fc2(F.gelu(self.fc1(x)))))


class TextLayer(nn.Module):
    """One BERT encoder layer."""

    def __init__(self, hidden_size: int, num_heads: int, ffn_size: int, dropout: float, attn_dropout: float,
                 eps: float) -> None:
        super().__init__()
        self.self_attn = AttentionBlock(MultiHeadAttention(hidden_size, num_heads, attn_dropout), hidden_size,
                                        dropout, eps)
        self.ffn = FeedForward(hidden_size, ffn_size, dropout, eps)

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        return self.ffn(self.self_attn(x, x, key_mask(mask)))


class PanoLayer(nn.Module):
    """Pre-LN self-attention layer of the panorama encoder (DUET's ``normalize_before=True``)."""

    def __init__(self, hidden_size: int, num_heads: int, ffn_size: int, dropout: float, attn_dropout: float,
                 eps: float = 1e-5) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden_size, eps=eps)
        self.attn = MultiHeadAttention(hidden_size, num_heads, attn_dropout)
        self.norm2 = nn.LayerNorm(hidden_size, eps=eps)
        self.fc1 = nn.Linear(hidden_size, ffn_size)
        self.fc2 = nn.Linear(ffn_size, hidden_size)
        self.dropout = Dropout(dropout)

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        h = self.norm1(x)
        x = x + self.dropout(self.attn(h, h, key_mask(mask)))
        h = self.fc2(self.dropout(F.gelu(self.fc1(self.norm2(x)))))
        return x + self.dropout(h)


class CrossModalLayer(nn.Module):
    """Visual->text cross-attention, visual self-attention, visual FFN; experts where ``moe.position`` says.

    ``moe.experts`` (``PositionSpec.replaces``) names the sub-modules built as experts: ``query`` / ``key`` /
    ``value`` / ``out`` (``MoELinear`` for the cross-attention's ``W_q`` / ``W_k`` / ``W_v`` / ``W_o``) and ``ffn``
    (``MoEFFN``); the others are dense. They are created in the same order either way, so a seed gives the same
    initial weights. With token routing the layer owns a ``router`` that decides per token for the tokens the
    position names (``PositionSpec.tokens``: visual inputs, text, or FFN inputs); with state-adaptive routing the
    decision comes from the branch and is shared by all its layers.
    """

    def __init__(self, hidden_size: int, num_heads: int, ffn_size: int, dropout: float, attn_dropout: float,
                 eps: float, moe: MoEConfig) -> None:
        super().__init__()
        experts, e = moe.experts, moe.num_experts  # PositionSpec checked them against moe.EXPERT_SLOTS

        def projection(slot: str) -> nn.Module:
            return MoELinear(hidden_size, hidden_size, e) if slot in experts else Projection(hidden_size, hidden_size)

        cross = MultiHeadAttention(hidden_size, num_heads, attn_dropout, query=projection("query"),
                                   key=projection("key"), value=projection("value"), out=projection("out"))
        self.cross_attn = AttentionBlock(cross, hidden_size, dropout, eps)
        self.self_attn = AttentionBlock(MultiHeadAttention(hidden_size, num_heads, attn_dropout), hidden_size,
                                        dropout, eps)
        self.ffn: nn.Module = (
            MoEFFN(hidden_size, ffn_size, e, dropout, eps) if "ffn" in experts
            else FeedForward(hidden_size, ffn_size, dropout, eps)
        )
        self.router = Router(hidden_size, e, moe.top_k) if moe.token_wise else None
        self.router_tokens = moe.position_spec.tokens if moe.token_wise else None

    def forward(
        self,
        x: Tensor,
        mask: Tensor,
        text: Tensor,
        text_mask: Tensor,
        self_attn_mask: Tensor | None = None,
        route: RoutingInfo | None = None,
        text_cache: dict | None = None,
        readout: Tensor | None = None,
    ) -> tuple[Tensor, RoutingInfo | None]:
        """``x`` (B, L, H) visual tokens; ``self_attn_mask`` overrides the plain key mask (graph-aware bias);
        ``text_cache`` (``TextState.cache``) keeps the text keys / values of dense ``W_k`` / ``W_v`` across steps.
        ``readout`` (B, R) indices: only these tokens' outputs are wanted (the last layer of a branch, whose other
        outputs no head reads). Every token still gives keys and values to the self-attention, but only the readout
        tokens query it and go through the FFN; the other positions come back as zeros (see ``supports_readout``).

        Returns the new visual tokens and, for token routing, this layer's decision.
        """
        route = self._token_route(route, visual=(x, mask), text=(text, text_mask))
        x = self.cross_attn(x, text, key_mask(text_mask), route, text_cache)
        attn_mask = key_mask(mask) if self_attn_mask is None else self_attn_mask
        if readout is None:
            queries, query_mask = x, mask
        else:
            if not self.supports_readout:
                raise RuntimeError("a layer whose token router reads the FFN inputs cannot skip tokens: it would "
                                   "change the balance loss")
            queries, query_mask = gather_tokens(x, readout), mask.gather(1, readout)
            if attn_mask.shape[2] > 1:  # per-query rows (the graph-aware bias): keep the readout rows
                _, heads, _, keys = attn_mask.shape
                attn_mask = attn_mask.gather(2, readout[:, None, :, None].expand(-1, heads, -1, keys))
        y = self.self_attn(queries, x, attn_mask)
        route = self._token_route(route, ffn_input=(y, query_mask))
        y = self.ffn(y, route, query_mask)
        if readout is not None:
            y = torch.zeros_like(x).scatter(1, readout.unsqueeze(-1).expand(-1, -1, x.shape[-1]), y)
        return y, route if self.router is not None else None

    def _token_route(self, route: RoutingInfo | None, **tokens: tuple[Tensor, Tensor]) -> RoutingInfo | None:
        """This layer's token decision if its router reads one of ``tokens`` (name -> (x, mask), the tokens
        available at this point of the layer), else ``route`` unchanged."""
        if self.router is not None and self.router_tokens in tokens:
            return self.router(*tokens[self.router_tokens])  # type: ignore[no-any-return]
        return route

    @property
    def supports_readout(self) -> bool:
        """False for a token router on the FFN inputs: with a readout it (and its balance loss) would see only the
        readout tokens."""
        return self.router_tokens != "ffn_input"


def gather_tokens(x: Tensor, index: Tensor) -> Tensor:
    """``x[b, index[b]]``: (B, L, H), (B, R) -> (B, R, H)."""
    return x.gather(1, index.unsqueeze(-1).expand(-1, -1, x.shape[-1]))


def readout_index(read: Tensor, size: int | None = None) -> Tensor:
    """(B, L) bool of the tokens whose outputs are read -> (B, R) indices, R = the most any sample reads.

    Each row lists its read positions first; a sample that reads fewer is filled up with some of its other
    positions (computed needlessly, never wrong), so the indices of a row are distinct and ``scatter`` is exact.
    ``size``: R counted by the caller on the host (the graph memory builds the masks there), so that sizing the
    readout does not wait for the device; None counts it here, a host read of a device value.
    """
    order = torch.sort((~read).to(torch.uint8), dim=1, stable=True).indices
    if size is None:
        size = int(read.sum(dim=1).max())
    elif not 0 < size <= read.shape[1]:
        raise ValueError(f"readout size {size} outside 1..{read.shape[1]} (the tokens of the branch)")
    return order[:, :size]


class ActionHead(nn.Module):
    """DUET's 2-layer scoring MLP: ``Linear -> ReLU -> LN -> Linear(1)``."""

    def __init__(self, hidden_size: int, input_size: int | None = None) -> None:
        super().__init__()
        self.hidden = nn.Linear(input_size or hidden_size, hidden_size)
        self.norm = nn.LayerNorm(hidden_size, eps=1e-12)
        self.out = nn.Linear(hidden_size, 1)

    def forward(self, x: Tensor) -> Tensor:
        return self.out(self.norm(torch.relu(self.hidden(x)))).squeeze(-1)


__all__ = [
    "ActionHead",
    "AttentionBlock",
    "CrossModalLayer",
    "FeedForward",
    "MultiHeadAttention",
    "PanoLayer",
    "TextLayer",
    "biased_key_mask",
    "gather_tokens",
    "key_mask",
    "readout_index",
]
