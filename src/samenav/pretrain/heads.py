"""Pretraining-only heads on top of :class:`samenav.models.policy.SAMEPolicy` (the policy itself is unchanged).

* ``MLMHead``: BERT's prediction head (dense, GELU, LayerNorm, decoder tied to the word embeddings + a bias).
* ``LangToVisionLayer``: DUET's ``forward_lang2visn`` path for MLM: the instruction attends to the trajectory's
  map nodes through each global cross-modal layer's own cross-attention, and to the current panorama through each
  local layer's (shared with navigation, so MLM trains them), each followed by a text self-attention and FFN that
  exist only here (DUET's ``lang_self_att`` / ``lang_inter``); the two branches' text outputs are summed (DUET).
* ``RegionClassifier``: DUET's MRC head (Linear, ReLU, LayerNorm, Linear(C)).

SAP and OG use the policy's own heads (global / local / fusion / object), which fine-tuning inherits.
Only these heads' weights stay out of the policy checkpoint that fine-tuning starts from.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from samenav.models.layers import AttentionBlock, FeedForward, MultiHeadAttention, key_mask
from samenav.models.moe import INIT_STD
from samenav.models.policy import SAMEPolicy


class MLMHead(nn.Module):
    """Masked-token logits over the vocabulary; the decoder shares the policy's word embedding matrix."""

    def __init__(self, word_embeddings: nn.Embedding, eps: float = 1e-12) -> None:
        super().__init__()
        vocab, hidden = word_embeddings.weight.shape
        self.dense = nn.Linear(hidden, hidden)
        self.norm = nn.LayerNorm(hidden, eps=eps)
        self.word_embeddings = [word_embeddings]  # a list: tied, not registered twice (the policy owns it)
        self.bias = nn.Parameter(torch.zeros(vocab))

    def forward(self, x: Tensor) -> Tensor:
        h = self.norm(F.gelu(self.dense(x)))
        return F.linear(h, self.word_embeddings[0].weight, self.bias)


class LangToVisionLayer(nn.Module):
    """Text queries attend to map nodes with ``cross`` (a global layer's cross-attention), then to each other."""

    def __init__(self, hidden_size: int, num_heads: int, ffn_size: int, dropout: float, attn_dropout: float,
                 eps: float) -> None:  # fmt: skip
        super().__init__()
        self.self_attn = AttentionBlock(MultiHeadAttention(hidden_size, num_heads, attn_dropout), hidden_size,
                                        dropout, eps)  # fmt: skip
        self.ffn = FeedForward(hidden_size, ffn_size, dropout, eps)

    def forward(self, text: Tensor, text_mask: Tensor, nodes: Tensor, node_mask: Tensor,
                cross: AttentionBlock) -> Tensor:  # fmt: skip
        x = cross(text, nodes, key_mask(node_mask))
        return self.ffn(self.self_attn(x, x, key_mask(text_mask)))


class RegionClassifier(nn.Module):
    """MRC logits over the view classes."""

    def __init__(self, hidden_size: int, num_classes: int) -> None:
        super().__init__()
        self.hidden = nn.Linear(hidden_size, hidden_size)
        self.norm = nn.LayerNorm(hidden_size, eps=1e-12)
        self.out = nn.Linear(hidden_size, num_classes)

    def forward(self, x: Tensor) -> Tensor:
        return self.out(self.norm(F.relu(self.hidden(x))))


class PretrainHeads(nn.Module):
    """The heads of the proxy tasks a run uses (``mlm`` needs the text side layers, ``mrc`` the class count)."""

    def __init__(self, policy: SAMEPolicy, *, mlm: bool, mrc_classes: int | None, num_heads: int, ffn_size: int,
                 dropout: float, attn_dropout: float, eps: float) -> None:  # fmt: skip
        super().__init__()
        hidden = policy.hidden_size
        self.mlm = MLMHead(policy.text_embeddings.word_embeddings, eps) if mlm else None
        self.lang_layers = nn.ModuleList(
            LangToVisionLayer(hidden, num_heads, ffn_size, dropout, attn_dropout, eps)
            for _ in policy.global_branch.layers
        ) if mlm else None  # fmt: skip
        self.local_lang_layers = nn.ModuleList(
            LangToVisionLayer(hidden, num_heads, ffn_size, dropout, attn_dropout, eps)
            for _ in policy.local_branch.layers
        ) if mlm else None  # fmt: skip
        self.mrc = RegionClassifier(hidden, mrc_classes) if mrc_classes else None
        self.apply(_init_normal)

    def lang_to_vision(self, policy: SAMEPolicy, text: Tensor, text_mask: Tensor, nodes: Tensor, node_mask: Tensor,
                       views: Tensor, view_mask: Tensor) -> Tensor:  # fmt: skip
        """DUET's MLM encoder path: the text through every global layer's cross-attention to the map ``nodes`` and,
        separately, every local layer's to the panorama ``views`` (each with its own text-side layer; the visual
        inputs stay fixed, as in DUET), summed."""
        assert self.lang_layers is not None and self.local_lang_layers is not None
        out = []
        for branch, langs, ctx, ctx_mask in ((policy.global_branch, self.lang_layers, nodes, node_mask),
                                             (policy.local_branch, self.local_lang_layers, views, view_mask)):
            x = text
            for layer, lang in zip(branch.layers, langs):
                x = lang(x, text_mask, ctx, ctx_mask, layer.cross_attn)
            out.append(x)
        return out[0] + out[1]


def _init_normal(module: nn.Module) -> None:
    """BERT's initialisation, as the policy's modules get."""
    if isinstance(module, nn.Linear):
        nn.init.normal_(module.weight, std=INIT_STD)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


__all__ = ["LangToVisionLayer", "MLMHead", "PretrainHeads", "RegionClassifier"]
