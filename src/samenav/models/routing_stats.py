"""Which experts were chosen, per task and per navigation step — for logging and the routing figures.

Feed ``update`` with ``NavOutput.routing``, the batch's task ids, the step index and (optionally) which elements
were still navigating after every ``navigate``;
``counts(router)`` is a ``(task, step, expert)`` tensor of top-k memberships (one per routing decision and chosen
expert; token routing counts every real token). Counts are plain CPU tensors: sum them across DDP ranks with
``all_reduce`` or ``merge``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

from samenav.data.episode import TASKS

from .inputs import RoutingInfo


class RoutingStats:
    """Accumulates ``counts[router][task, step, expert]``; steps grow as they come."""

    def __init__(self, num_tasks: int = len(TASKS), task_names: tuple[str, ...] = TASKS) -> None:
        self.num_tasks = num_tasks
        self.task_names = task_names
        self._counts: dict[str, Tensor] = {}

    @property
    def routers(self) -> list[str]:
        return list(self._counts)

    def update(self, routing: Mapping[str, RoutingInfo], task_ids: Tensor, step: int,
               active: Tensor | None = None) -> None:
        """Add one step's decisions. ``task_ids`` (B,) of the batch; ``active`` (B,) bool: elements that had not
        stopped yet (the finished ones still run through the batch but their decisions are not counted)."""
        task_ids = task_ids.detach().cpu().long()
        batch = task_ids.shape[0]
        for name, info in routing.items():
            num_experts, top_k = info.probs.shape[-1], info.topk_idx.shape[-1]
            idx = info.topk_idx.detach().cpu().reshape(-1, top_k)
            if idx.shape[0] % batch:
                raise ValueError(f"router {name!r}: {idx.shape[0]} decisions do not split over a batch of {batch}")
            per_sample = idx.shape[0] // batch  # 1 for state-adaptive routing, tokens per sample for token routing
            row_task = task_ids.repeat_interleave(per_sample)
            keep = torch.ones(idx.shape[0], dtype=torch.bool)
            if info.mask is not None:
                keep &= info.mask.detach().cpu().reshape(-1)
            if active is not None:
                keep &= torch.as_tensor(active).detach().cpu().bool().repeat_interleave(per_sample)
            idx, row_task = idx[keep], row_task[keep]
            chosen = torch.zeros(idx.shape[0], num_experts, dtype=torch.long).scatter_(1, idx, 1)
            per_task = torch.zeros(self.num_tasks, num_experts, dtype=torch.long).index_add_(0, row_task, chosen)
            counts = self._grow(name, step + 1, num_experts)
            counts[:, step] += per_task

    def _grow(self, name: str, steps: int, num_experts: int) -> Tensor:
        counts = self._counts.get(name)
        if counts is None:
            counts = torch.zeros(self.num_tasks, steps, num_experts, dtype=torch.long)
        elif counts.shape[1] < steps:
            pad = counts.new_zeros(self.num_tasks, steps - counts.shape[1], counts.shape[2])
            counts = torch.cat([counts, pad], dim=1)
        self._counts[name] = counts
        return counts

    def counts(self, router: str | None = None) -> Tensor:
        """``(task, step, expert)`` counts of one router, or summed over all routers when ``router`` is None."""
        if router is not None:
            return self._counts[router].clone()
        if not self._counts:
            return torch.zeros(self.num_tasks, 0, 0, dtype=torch.long)
        steps = max(c.shape[1] for c in self._counts.values())
        total = None
        for name in self._counts:
            c = self._grow(name, steps, self._counts[name].shape[2])
            total = c.clone() if total is None else total + c
        assert total is not None
        return total

    def frequencies(self, router: str | None = None) -> Tensor:
        """Counts normalised over experts: the share of each expert per (task, step); zeros where nothing ran."""
        c = self.counts(router).double()
        return c / c.sum(dim=-1, keepdim=True).clamp_min(1.0)

    def scalars(self, prefix: str = "routing") -> dict[str, float]:
        """Flat ``{prefix/router/task/expert_e: share}`` over all steps, for a metrics logger (tasks that routed)."""
        out: dict[str, float] = {}
        for name, c in self._counts.items():
            per_task = c.sum(dim=1).double()  # (task, expert)
            totals = per_task.sum(dim=-1)
            for t in totals.nonzero().flatten().tolist():
                task = self.task_names[t] if t < len(self.task_names) else str(t)
                for e, share in enumerate((per_task[t] / totals[t]).tolist()):
                    out[f"{prefix}/{name}/{task}/expert_{e}"] = share
        return out

    def merge(self, other: RoutingStats) -> None:
        for name, c in other._counts.items():
            mine = self._grow(name, c.shape[1], c.shape[2])
            mine[:, : c.shape[1]] += c

    def reset(self) -> None:
        self._counts.clear()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"tasks": [...], "routers": {name: [[[count per expert] per step] per task]}}``."""
        return {"tasks": list(self.task_names[: self.num_tasks]),
                "routers": {name: c.tolist() for name, c in self._counts.items()}}


__all__ = ["RoutingStats"]
