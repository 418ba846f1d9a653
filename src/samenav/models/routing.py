"""Routing features ``x_r``: what a branch's router looks at (paper §3.1–3.2), declared as data.

Every value of ``moe.routing`` is one ``RoutingSpec`` in ``ROUTINGS``; a per-sample one names the parts it reads
(``FEATURE_PARTS``) and whether it adds the task embedding ``E^task``, and ``RoutingFeature`` builds itself from it:

* ``none``: dense DUET, no experts; ``token``: every layer routes each of its tokens (Shazeer et al.), no feature;
* ``task``: ``E^task`` = Embedding(task id) (task-wise MoE); ``text``: the instruction's ``[CLS]``;
  ``text_task``: ``[CLS] + E^task``;
* ``multi`` (SAME): ``W_m [masked mean of the branch's visual tokens; [CLS]]``; ``multi_task``: ``multi + E^task``.

Several parts are concatenated and merged by ``W_m: n h -> h`` (``merge``); a single part is used as it is.
Everything is per sample: the visual mean counts only real tokens, so neither padding nor the other samples of the
batch change a decision. A new routing feature is one ``ROUTINGS`` entry (plus ``conf/moe/routing/<name>.yaml``
for the ``moe/routing=<name>`` choice): ``docs/extending.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor, nn

from .inputs import TextState, masked_mean

Granularity = Literal["dense", "sample", "token"]
GRANULARITIES: tuple[str, ...] = ("dense", "sample", "token")

# (text, the branch's visual tokens (B, L, H), their mask (B, L)) -> one (B, H) feature per sample
FeaturePart = Callable[[TextState, Tensor, Tensor], Tensor]


def _cls(text: TextState, visual: Tensor, visual_mask: Tensor) -> Tensor:
    return text.cls


def _visual_mean(text: TextState, visual: Tensor, visual_mask: Tensor) -> Tensor:
    return masked_mean(visual, visual_mask)


def _text_mean(text: TextState, visual: Tensor, visual_mask: Tensor) -> Tensor:
    return masked_mean(text.embeds, text.mask)


FEATURE_PARTS: dict[str, FeaturePart] = {
    "cls": _cls,  # the instruction's [CLS]
    "visual_mean": _visual_mean,  # mean of the branch's real input tokens at this step
    "text_mean": _text_mean,  # mean of the instruction's real tokens
}


@dataclass(frozen=True)
class RoutingSpec:
    """One ``moe.routing`` value: how often routers decide and, per sample, what they read.

    ``granularity``: ``dense`` (no experts), ``token`` (each layer routes each token; no feature) or ``sample``
    (one decision per sample per step per branch, from ``parts`` merged by ``W_m`` and/or ``+ E^task``).
    """

    granularity: Granularity = "sample"
    parts: tuple[str, ...] = ()  # FEATURE_PARTS names, concatenated in this order
    task: bool = False  # add the task embedding E^task

    def __post_init__(self) -> None:
        if self.granularity not in GRANULARITIES:
            raise ValueError(f"unknown routing granularity {self.granularity!r}; valid: {', '.join(GRANULARITIES)}")
        unknown = [p for p in self.parts if p not in FEATURE_PARTS]
        if unknown:
            raise ValueError(f"unknown routing feature parts {unknown}; valid: {', '.join(FEATURE_PARTS)}")
        if self.granularity == "sample" and not (self.parts or self.task):
            raise ValueError("a per-sample routing reads nothing: give it parts (FEATURE_PARTS) or task=True")
        if self.granularity != "sample" and (self.parts or self.task):
            raise ValueError(f"{self.granularity!r} routing has no per-sample feature: parts / task need "
                             f"granularity='sample', got {self}")


ROUTINGS: dict[str, RoutingSpec] = {
    "none": RoutingSpec("dense"),
    "token": RoutingSpec("token"),
    "task": RoutingSpec(task=True),
    "text": RoutingSpec(parts=("cls",)),
    "text_task": RoutingSpec(parts=("cls",), task=True),
    "multi": RoutingSpec(parts=("visual_mean", "cls")),
    "multi_task": RoutingSpec(parts=("visual_mean", "cls"), task=True),
}


def routing_spec(name: str) -> RoutingSpec:
    """The declaration of ``moe.routing=name``, or a ValueError listing the valid choices."""
    if name not in ROUTINGS:
        raise ValueError(f"unknown MoE routing {name!r}; valid choices: {', '.join(ROUTINGS)}")
    return ROUTINGS[name]


class RoutingFeature(nn.Module):
    """One ``(B, H)`` routing feature per sample for a branch's router, assembled from ``ROUTINGS[name]``."""

    def __init__(self, name: str, hidden_size: int, num_tasks: int) -> None:
        super().__init__()
        spec = routing_spec(name)
        if spec.granularity != "sample":
            per_sample = [n for n, s in ROUTINGS.items() if s.granularity == "sample"]
            raise ValueError(f"routing {name!r} has no per-sample feature; per-sample routings: "
                             f"{', '.join(per_sample)}")
        self.name, self.parts = name, spec.parts
        n = len(spec.parts)
        self.merge = nn.Linear(n * hidden_size, hidden_size) if n > 1 else None  # W_m
        self.task_embedding = nn.Embedding(num_tasks, hidden_size) if spec.task else None

    def forward(self, text: TextState, visual: Tensor, visual_mask: Tensor) -> Tensor:
        """``visual`` (B, L, H) are the branch's input tokens at this step, ``visual_mask`` (B, L) bool."""
        parts = [FEATURE_PARTS[p](text, visual, visual_mask) for p in self.parts]
        feature = self.merge(torch.cat(parts, dim=-1)) if self.merge is not None else (parts[0] if parts else None)
        if self.task_embedding is not None:
            task = self.task_embedding(text.task_ids)
            feature = task if feature is None else feature + task
        assert feature is not None  # RoutingSpec: a per-sample routing reads parts or the task
        return feature


__all__ = ["FEATURE_PARTS", "GRANULARITIES", "ROUTINGS", "RoutingFeature", "RoutingSpec", "routing_spec"]
