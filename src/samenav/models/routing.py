"""Routing features ``x_r``: what a branch's router looks at (paper §3.1–3.2).

=============  ===========================================================================
``task``       ``E^task`` = Embedding(task id)                      (task-wise MoE)
``text``       the instruction's ``[CLS]``                           (language-aware)
``text_task``  ``[CLS] + E^task``
``multi``      ``W_m [masked mean of the branch's visual tokens; [CLS]]``, ``W_m: 2h -> h``  (SAME)
``multi_task`` ``multi + E^task``
=============  ===========================================================================

``token`` routing has no per-sample feature (each layer routes its own tokens) and ``none`` is dense DUET.
Everything here is per sample: the visual mean counts only real tokens, so neither padding nor the other
samples of the batch change a decision.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .inputs import TextState, masked_mean
from .moe import STATE_ROUTING_TYPES


class RoutingFeature(nn.Module):
    """One ``(B, H)`` routing feature per sample for the state-adaptive / task-wise routers."""

    def __init__(self, kind: str, hidden_size: int, num_tasks: int) -> None:
        super().__init__()
        if kind not in STATE_ROUTING_TYPES:
            raise ValueError(
                f"unknown per-sample routing feature {kind!r}; valid choices: {', '.join(STATE_ROUTING_TYPES)}"
            )
        self.kind = kind
        self.merge = nn.Linear(2 * hidden_size, hidden_size) if kind.startswith("multi") else None  # W_m
        self.task_embedding = nn.Embedding(num_tasks, hidden_size) if kind.endswith("task") else None

    def forward(self, text: TextState, visual: Tensor, visual_mask: Tensor) -> Tensor:
        """``visual`` (B, L, H) are the branch's input tokens at this step, ``visual_mask`` (B, L) bool."""
        if self.kind == "task":
            assert self.task_embedding is not None
            return self.task_embedding(text.task_ids)
        if self.merge is not None:
            feature = self.merge(torch.cat([masked_mean(visual, visual_mask), text.cls], dim=-1))
        else:
            feature = text.cls
        if self.task_embedding is not None:
            feature = feature + self.task_embedding(text.task_ids)
        return feature


__all__ = ["RoutingFeature"]
