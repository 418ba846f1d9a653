"""SAMEPolicy: the DUET dual-scale graph transformer with State-Adaptive Mixture of Experts.

Three calls per episode, in the order the agent makes them (``docs/architecture.md``):

* ``encode_text(TextInputs) -> TextState`` once per episode (BERT layers);
* ``encode_panorama(PanoramaInputs) -> PanoramaState`` once per step (36 views + objects, panorama encoder);
* ``navigate(TextState, PanoramaState, NavInputs) -> NavOutput`` once per step: the global branch over the
  topological map (graph-aware self-attention), the local branch over the current panorama, dynamic fusion of
  their action scores, object grounding. Each branch with MoE has its own router; state-adaptive routing decides
  once per sample per step and every cross-modal layer of the branch reuses the decision.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
import torch
from torch import Tensor, nn

from samenav.tasks import num_tasks as embedding_rows

from .dropout import Dropout
from .inputs import NavInputs, NavOutput, PanoramaInputs, PanoramaState, RoutingInfo, TextInputs, TextState
from .layers import ActionHead, CrossModalLayer, PanoLayer, TextLayer, biased_key_mask, readout_index
from .moe import INIT_STD, MoEConfig, Router, combine_balance
from .routing import RoutingFeature

log = logging.getLogger(__name__)
Mask = TypeVar("Mask", Tensor, np.ndarray)  # a bool mask on the device (policy) or on the host (graph memory)

NAV_TYPE_VIEW, NAV_TYPE_CANDIDATE, NAV_TYPE_OBJECT = 0, 1, 2  # DUET's nav-type embedding rows
BOX_FEAT_DIM = 3  # [h/H, w/W, area]; views use [1, 1, 1]


class TextEmbeddings(nn.Module):
    """BERT input embeddings: word + position + token type, LayerNorm, dropout."""

    def __init__(self, vocab_size: int, hidden_size: int, max_len: int, type_vocab_size: int, dropout: float,
                 eps: float) -> None:
        super().__init__()
        self.word_embeddings = nn.Embedding(vocab_size, hidden_size, padding_idx=0)
        self.position_embeddings = nn.Embedding(max_len, hidden_size)
        self.token_type_embeddings = nn.Embedding(type_vocab_size, hidden_size)
        self.norm = nn.LayerNorm(hidden_size, eps=eps)
        self.dropout = Dropout(dropout)

    def forward(self, ids: Tensor) -> Tensor:
        positions = torch.arange(ids.shape[1], device=ids.device)
        x = self.word_embeddings(ids) + self.position_embeddings(positions) + self.token_type_embeddings.weight[0]
        return self.dropout(self.norm(x))


class PanoramaEmbeddings(nn.Module):
    """Panorama token = LN(Linear(img)) + LN(Linear([angle; box])) + nav-type embedding (+ token type 1), LN."""

    def __init__(self, hidden_size: int, img_feat_dim: int, obj_feat_dim: int | None, angle_feat_dim: int,
                 dropout: float) -> None:
        super().__init__()
        self.img_linear = nn.Linear(img_feat_dim, hidden_size)
        self.img_norm = nn.LayerNorm(hidden_size, eps=1e-12)
        # objects share the image projection when their features come from the same extractor (DUET's rule)
        separate = obj_feat_dim is not None and obj_feat_dim != img_feat_dim
        self.obj_linear = nn.Linear(obj_feat_dim, hidden_size) if separate else None
        self.obj_norm = nn.LayerNorm(hidden_size, eps=1e-12) if separate else None
        self.loc_linear = nn.Linear(angle_feat_dim + BOX_FEAT_DIM, hidden_size)
        self.loc_norm = nn.LayerNorm(hidden_size, eps=1e-12)
        self.nav_type_embedding = nn.Embedding(3, hidden_size)
        self.norm = nn.LayerNorm(hidden_size, eps=1e-12)
        self.dropout = Dropout(dropout)

    def project_objects(self, feats: Tensor) -> Tensor:
        if self.obj_linear is not None and self.obj_norm is not None:
            return self.obj_norm(self.obj_linear(feats))
        return self.img_norm(self.img_linear(feats))


class PositionEmbedding(nn.Module):
    """``LN(Linear(position features))`` — DUET's ``vp_pos_embeddings`` (14) and ``gmap_pos_embeddings`` (7)."""

    def __init__(self, in_features: int, hidden_size: int) -> None:
        super().__init__()
        self.linear = nn.Linear(in_features, hidden_size)
        self.norm = nn.LayerNorm(hidden_size, eps=1e-12)

    def forward(self, x: Tensor) -> Tensor:
        return self.norm(self.linear(x))


class CrossModalBranch(nn.Module):
    """A stack of cross-modal layers plus, for state-adaptive routing, the branch's routing feature and router."""

    def __init__(self, name: str, num_layers: int, hidden_size: int, num_heads: int, ffn_size: int, dropout: float,
                 attn_dropout: float, eps: float, moe: MoEConfig, num_tasks: int) -> None:
        super().__init__()
        self.name = name
        self.layers = nn.ModuleList(
            CrossModalLayer(hidden_size, num_heads, ffn_size, dropout, attn_dropout, eps, moe)
            for _ in range(num_layers)
        )
        self.routing_feature = RoutingFeature(moe.routing, hidden_size, num_tasks) if moe.state_adaptive else None
        self.router = Router(hidden_size, moe.num_experts, moe.top_k) if moe.state_adaptive else None

    def forward(self, x: Tensor, mask: Tensor, text: TextState, self_attn_mask: Tensor | None = None,
                read: Tensor | None = None, read_size: int | None = None) -> tuple[Tensor, dict[str, RoutingInfo]]:
        """``read`` (B, L) bool: the tokens whose outputs the heads use; the last layer computes only those
        (``CrossModalLayer``'s ``readout``), the others come back as zeros. None = every token. ``read_size``: the
        most ``read`` tokens of any sample, when the caller counted them on the host (``readout_index``)."""
        routing: dict[str, RoutingInfo] = {}
        route = None
        if self.router is not None and self.routing_feature is not None:
            route = self.router(self.routing_feature(text, x, mask))  # one decision per sample for this step
            routing[self.name] = route
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            readout = (readout_index(read, read_size) if i == last and read is not None and layer.supports_readout
                       else None)
            x, token_route = layer(x, mask, text.embeds, text.mask, self_attn_mask, route, text.cache, readout)
            if token_route is not None:
                routing[f"{self.name}.{i}"] = _flatten_rows(token_route)
        return x, routing


class LocalBranch(CrossModalBranch):
    """Fine scale: [stop] + the current panorama's tokens, + Linear(14) position features."""

    def __init__(self, angle_feat_dim: int, **kwargs: Any) -> None:
        super().__init__("local", **kwargs)
        self.pos_embeddings = PositionEmbedding(2 * angle_feat_dim + 6, kwargs["hidden_size"])


class GlobalBranch(CrossModalBranch):
    """Coarse scale: the topological map, + step embedding + Linear(7) position features, graph-aware attention."""

    def __init__(self, angle_feat_dim: int, max_action_steps: int, **kwargs: Any) -> None:
        super().__init__("global", **kwargs)
        hidden = kwargs["hidden_size"]
        self.pos_embeddings = PositionEmbedding(angle_feat_dim + 3, hidden)
        self.step_embeddings = nn.Embedding(max_action_steps, hidden)
        self.graph_bias = nn.Linear(1, 1)  # attention logits + Linear(1,1)(pairwise graph distance)


def _flatten_rows(info: RoutingInfo) -> RoutingInfo:
    """Token decisions (B, L, .) -> the contract's (B*L, .) rows with a (B*L,) mask."""
    e, k = info.probs.shape[-1], info.topk_idx.shape[-1]
    mask = None if info.mask is None else info.mask.reshape(-1)
    return RoutingInfo(info.probs.reshape(-1, e), info.topk_idx.reshape(-1, k), info.topk_weight.reshape(-1, k), mask)


def dynamic_fusion(
    global_scores: Tensor,
    local_scores: Tensor,
    fuse_weight: Tensor,
    gmap_visited: Tensor,
    gmap_mask: Tensor,
    local_nav_mask: Tensor,
    local_to_global: Tensor,
) -> tuple[Tensor, Tensor, Tensor]:
    """DUET's dynamic fusion, vectorised over the batch.

    ``global = w * s_g`` (visited and padded nodes -> -inf), ``local = (1 - w) * s_l`` (non-navigable -> -inf);
    ``fused = global`` plus: the local stop score on node 0; each unvisited neighbour's local score on its node
    (``local_to_global``; several views of one node add up); and the summed local scores of the already visited
    neighbours on every unvisited non-neighbour node (reaching them means backtracking through a visited node).
    Like DUET, scores (logits), not probabilities, are summed.

    Returns ``(global_logits, local_logits, fused_logits)``.
    """
    w = fuse_weight.unsqueeze(1)
    neg_inf = float("-inf")
    global_logits = (global_scores * w).masked_fill(gmap_visited | ~gmap_mask, neg_inf)
    local_logits = (local_scores * (1 - w)).masked_fill(~local_nav_mask, neg_inf)

    node = local_to_global.clamp_min(0)
    candidate = local_nav_mask & (local_to_global > 0)
    to_visited = candidate & gmap_visited.gather(1, node)
    to_new = candidate & ~to_visited
    zero = local_logits.new_zeros(())
    neighbour_scores = torch.zeros_like(global_logits).scatter_add(1, node, torch.where(to_new, local_logits, zero))
    hits = torch.zeros(gmap_mask.shape, dtype=torch.long, device=node.device).scatter_add(1, node, to_new.long())
    is_neighbour = hits > 0
    backtrack = torch.where(to_visited, local_logits, zero).sum(dim=1, keepdim=True)
    others = gmap_mask & ~gmap_visited & ~is_neighbour
    others[:, 0] = False
    fused = global_logits + neighbour_scores + torch.where(others, backtrack, zero)
    fused = torch.cat([fused[:, :1] + local_logits[:, :1], fused[:, 1:]], dim=1)
    return global_logits, local_logits, fused


def head_reads(gmap_mask: Mask, gmap_visited: Mask, local_nav_mask: Mask, local_mask: Mask,
               num_views: int) -> tuple[Mask, Mask]:
    """The tokens whose last-layer outputs the heads read, (B, N) and (B, 1 + L) bool: map node 0 (stop, fusion
    weight) and the unvisited nodes; the local stop token, the candidate views and the real objects.

    The same code runs on the policy's device tensors and on the graph memory's host arrays (numpy), so the
    memory counts the readout widths (``NavInputs.read_sizes``) by the very rule the policy applies.
    """
    first_obj = 1 + num_views
    g_read = gmap_mask & ~gmap_visited
    l_read = local_nav_mask | False  # a new array, numpy's or torch's
    l_read[:, first_obj:] |= local_mask[:, first_obj:]
    g_read[:, 0] = l_read[:, 0] = True
    return g_read, l_read


def read_sizes(reads: tuple[Mask, Mask]) -> tuple[int, int]:
    """``NavInputs.read_sizes`` of host masks from ``head_reads``: the most tokens any sample reads per branch."""
    return int(reads[0].sum(1).max()), int(reads[1].sum(1).max())


def _zero_touch(*modules: nn.Module | None) -> Tensor | float:
    """``0 * sum(params)``: gives skipped modules a (zero) gradient so DDP never waits for them."""
    total: Tensor | float = 0.0
    for m in modules:
        if m is not None:
            for p in m.parameters():
                total = total + p.sum() * 0.0
    return total


class SAMEPolicy(nn.Module):
    """DUET + SAME. Hyperparameters mirror ``conf/model/*.yaml``; ``moe`` is the ``cfg.moe`` node (or None = dense).

    ``text_init``: a BERT-format checkpoint (file or directory) or ``"minilm"`` for the installed
    MiniLM-L6-H384 weights; the first ``num_text_layers`` BERT layers initialise the text encoder.
    ``ddp_safe``: give modules a step did not use (object projection / grounding head on tasks without objects)
    a zero gradient, so every parameter has a gradient every step.
    """

    def __init__(
        self,
        hidden_size: int = 768,
        num_heads: int = 12,
        ffn_size: int = 3072,
        num_text_layers: int = 9,
        num_pano_layers: int = 2,
        num_local_layers: int = 4,
        num_global_layers: int = 4,
        img_feat_dim: int = 512,
        obj_feat_dim: int | None = None,
        angle_feat_dim: int = 4,
        vocab_size: int = 30522,
        max_text_len: int = 512,
        type_vocab_size: int = 2,
        max_action_steps: int = 100,
        num_tasks: int = embedding_rows(),  # the registry's: continuous twins share their task's row
        dropout: float = 0.1,
        attn_dropout: float = 0.1,
        feat_dropout: float = 0.4,
        layer_norm_eps: float = 1e-12,
        text_init: str | None = None,
        ddp_safe: bool = True,
        moe: MoEConfig | Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.moe_config = MoEConfig.from_any(moe)
        self.hidden_size = hidden_size
        self.ddp_safe = ddp_safe
        # the last cross-modal layer of each branch computes only the outputs the heads read; False computes every
        # token, as DUET does (same scores and gradients: the reference the tests and benchmarks compare with)
        self.readout = True
        eps = layer_norm_eps
        self.text_embeddings = TextEmbeddings(vocab_size, hidden_size, max_text_len, type_vocab_size, dropout, eps)
        self.text_layers = nn.ModuleList(
            TextLayer(hidden_size, num_heads, ffn_size, dropout, attn_dropout, eps) for _ in range(num_text_layers)
        )
        self.feat_dropout = Dropout(feat_dropout)
        self.pano_embeddings = PanoramaEmbeddings(hidden_size, img_feat_dim, obj_feat_dim, angle_feat_dim, dropout)
        self.pano_layers = nn.ModuleList(
            PanoLayer(hidden_size, num_heads, ffn_size, dropout, attn_dropout) for _ in range(num_pano_layers)
        )
        self.pano_norm = nn.LayerNorm(hidden_size, eps=1e-12)
        branch = dict(hidden_size=hidden_size, num_heads=num_heads, ffn_size=ffn_size, dropout=dropout,
                      attn_dropout=attn_dropout, eps=eps, moe=self.moe_config, num_tasks=num_tasks)
        self.local_branch = LocalBranch(angle_feat_dim, num_layers=num_local_layers, **branch)
        self.global_branch = GlobalBranch(angle_feat_dim, max_action_steps, num_layers=num_global_layers, **branch)
        self.global_head = ActionHead(hidden_size)
        self.local_head = ActionHead(hidden_size)
        self.fuse_head = ActionHead(hidden_size, input_size=2 * hidden_size)
        self.obj_head = ActionHead(hidden_size)
        self.apply(_init_bert)
        if text_init:
            from .weights import load_bert_weights

            report = load_bert_weights(self, text_init)
            log.info("text encoder initialised from %s: %s", text_init, report.summary())

    # -- per episode -------------------------------------------------------------------------------------------
    def encode_text(self, inputs: TextInputs) -> TextState:
        x = self.text_embeddings(inputs.ids)
        for layer in self.text_layers:
            x = layer(x, inputs.mask)
        return TextState(embeds=x, mask=inputs.mask, task_ids=inputs.task_ids)

    # -- per step ----------------------------------------------------------------------------------------------
    def encode_panorama(self, inputs: PanoramaInputs) -> PanoramaState:
        emb = self.pano_embeddings
        b, v, _ = inputs.view_feats.shape
        tokens = [emb.img_norm(emb.img_linear(self.feat_dropout(inputs.view_feats)))]
        locs = [torch.cat([inputs.view_angles, inputs.view_angles.new_ones(b, v, BOX_FEAT_DIM)], dim=-1)]
        types = [inputs.cand_mask.long()]  # NAV_TYPE_CANDIDATE where navigable, else NAV_TYPE_VIEW
        masks = [inputs.view_mask]
        if inputs.obj_feats is not None and inputs.num_objects > 0:
            assert inputs.obj_angles is not None and inputs.obj_boxes is not None and inputs.obj_mask is not None
            tokens.append(emb.project_objects(self.feat_dropout(inputs.obj_feats)))
            locs.append(torch.cat([inputs.obj_angles, inputs.obj_boxes], dim=-1))
            types.append(torch.full_like(inputs.obj_mask, NAV_TYPE_OBJECT, dtype=torch.long))
            masks.append(inputs.obj_mask)
            unused = None
        else:
            unused = (emb.obj_linear, emb.obj_norm)
        mask = torch.cat(masks, dim=1)
        x = (
            torch.cat(tokens, dim=1)
            + emb.loc_norm(emb.loc_linear(torch.cat(locs, dim=1)))
            + emb.nav_type_embedding(torch.cat(types, dim=1))
            + self.text_embeddings.token_type_embeddings.weight[1]
        )
        x = emb.dropout(emb.norm(x))
        for layer in self.pano_layers:
            x = layer(x, mask)
        x = self.pano_norm(x)
        if unused is not None and self._touch_unused():
            x = x + _zero_touch(*unused)
        return PanoramaState(embeds=x, mask=mask, num_views=v)

    def navigate(self, text: TextState, pano: PanoramaState, nav: NavInputs) -> NavOutput:
        """One decision over the map nodes (index 0 = stop). ``pano`` is already inside ``nav.local_embeds``."""
        del pano  # the graph memory copied the panorama embeddings into nav.local_embeds / nav.gmap_embeds
        gb, lb = self.global_branch, self.local_branch
        g_x = nav.gmap_embeds + gb.step_embeddings(nav.gmap_step_ids) + gb.pos_embeddings(nav.gmap_pos_fts)
        graph_bias = gb.graph_bias(nav.gmap_pair_dists.unsqueeze(-1).to(g_x.dtype)).squeeze(-1)
        # the last layer of each branch computes only the tokens the heads read (head_reads), sized by the counts
        # the graph memory made on the host (NavInputs.read_sizes) or, without them, read from the device
        first_obj = 1 + nav.num_views
        g_read, l_read = head_reads(nav.gmap_mask, nav.gmap_visited, nav.local_nav_mask, nav.local_mask,
                                    nav.num_views)
        g_size, l_size = nav.read_sizes if nav.read_sizes is not None else (None, None)
        if not self.readout:
            g_read = l_read = None
        g_out, g_routing = gb(g_x, nav.gmap_mask, text, biased_key_mask(nav.gmap_mask, graph_bias), g_read, g_size)
        l_x = nav.local_embeds + lb.pos_embeddings(nav.local_pos_fts)
        l_out, l_routing = lb(l_x, nav.local_mask, text, read=l_read, read_size=l_size)

        fuse_weight = torch.sigmoid(self.fuse_head(torch.cat([g_out[:, 0], l_out[:, 0]], dim=-1)))
        global_logits, local_logits, fused_logits = dynamic_fusion(
            self.global_head(g_out), self.local_head(l_out), fuse_weight,
            nav.gmap_visited, nav.gmap_mask, nav.local_nav_mask, nav.local_to_global,
        )
        if l_out.shape[1] > first_obj:
            obj_logits = self.obj_head(l_out[:, first_obj:]).masked_fill(~nav.local_mask[:, first_obj:], float("-inf"))
        else:
            obj_logits = None
            if self._touch_unused():
                fused_logits = fused_logits + _zero_touch(self.obj_head)

        routing = {**g_routing, **l_routing}
        reduction = self.moe_config.balance_reduction
        loss = combine_balance(routing, reduction) if routing else fused_logits.new_zeros(())
        return NavOutput(
            global_logits=global_logits,
            local_logits=local_logits,
            fused_logits=fused_logits,
            fuse_weight=fuse_weight,
            obj_logits=obj_logits,
            balance_loss=loss,
            routing=routing,
        )

    def forward(self, text: TextState, pano: PanoramaState, nav: NavInputs) -> NavOutput:
        return self.navigate(text, pano, nav)

    def _touch_unused(self) -> bool:
        return self.ddp_safe and self.training and torch.is_grad_enabled()


def _init_bert(module: nn.Module) -> None:
    """BERT initialisation (normal 0.02, zero bias, unit LayerNorm); MoE modules initialise themselves."""
    if isinstance(module, nn.Linear | nn.Embedding):
        nn.init.normal_(module.weight, std=INIT_STD)
        if isinstance(module, nn.Linear) and module.bias is not None:
            nn.init.zeros_(module.bias)
        if isinstance(module, nn.Embedding) and module.padding_idx is not None:
            with torch.no_grad():
                module.weight[module.padding_idx].zero_()
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


__all__ = [
    "CrossModalBranch",
    "GlobalBranch",
    "LocalBranch",
    "SAMEPolicy",
    "dynamic_fusion",
    "head_reads",
    "read_sizes",
]
