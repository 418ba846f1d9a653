"""Which experts the MoE routers chose, per task, router and navigation step.

The paper's analysis (and ``samenav.tables`` figures) asks whether routing is state-adaptive: do tasks and time
steps use different experts? Counts are accumulated from each rollout's detached ``RoutingInfo`` records, so they
cost no gradient memory, and merge across DDP ranks by addition.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from samenav.data.episode import TASKS


class RoutingStats:
    """``counts[task][router]`` is a (steps, experts) array of top-k selections of active samples."""

    def __init__(self) -> None:
        self.counts: dict[str, dict[str, np.ndarray]] = {}

    def __bool__(self) -> bool:
        return bool(self.counts)

    def add(self, routing: Sequence[Mapping[str, Any]], active: Sequence[Any], task_ids: Any) -> None:
        """Add one rollout: ``routing[t][router]`` RoutingInfo, ``active[t]`` (B,) bool, ``task_ids`` (B,)."""
        tasks = np.asarray(task_ids.cpu() if hasattr(task_ids, "cpu") else task_ids).astype(np.int64)
        b_size = len(tasks)
        for t, (step, act) in enumerate(zip(routing, active)):
            act = np.asarray(act.cpu() if hasattr(act, "cpu") else act, dtype=bool)
            for name, info in step.items():
                idx = info.topk_idx.cpu().numpy()
                num_experts = info.probs.shape[-1]
                rows = idx.shape[0]
                if rows == b_size:
                    sample = np.arange(b_size)
                    keep = act.copy()
                elif rows % b_size == 0:  # token routing: rows are (B, T) flattened
                    sample = np.repeat(np.arange(b_size), rows // b_size)
                    keep = act[sample]
                    if info.mask is not None:
                        keep &= info.mask.cpu().numpy().astype(bool).reshape(-1)
                else:
                    raise ValueError(
                        f"routing[{t}][{name!r}]: {rows} routing rows for a batch of {b_size}; expected one per "
                        "sample (state-adaptive routing) or a multiple of it (token routing, B x tokens)"
                    )
                for task_idx in np.unique(tasks[sample[keep]]) if keep.any() else ():
                    sel = keep & (tasks[sample] == task_idx)
                    hist = np.bincount(idx[sel].ravel(), minlength=num_experts)
                    self._row(TASKS[task_idx], name, t, num_experts)[t] += hist

    def _row(self, task: str, router: str, step: int, num_experts: int) -> np.ndarray:
        per_task = self.counts.setdefault(task, {})
        arr = per_task.get(router)
        if arr is None or arr.shape[0] <= step:
            grown = np.zeros((max(step + 1, 2 * (0 if arr is None else arr.shape[0])), num_experts), dtype=np.int64)
            if arr is not None:
                grown[: arr.shape[0]] = arr
            per_task[router] = arr = grown
        return arr

    def merge(self, other: RoutingStats) -> RoutingStats:
        for task, routers in other.counts.items():
            for router, arr in routers.items():
                mine = self._row(task, router, arr.shape[0] - 1, arr.shape[1])
                mine[: arr.shape[0]] += arr
        return self

    def usage(self) -> dict[str, dict[str, np.ndarray]]:
        """Fraction of selections per expert, over all steps: ``usage[task][router]`` (experts,)."""
        out: dict[str, dict[str, np.ndarray]] = {}
        for task, routers in self.counts.items():
            for router, arr in routers.items():
                total = arr.sum()
                if total:
                    out.setdefault(task, {})[router] = arr.sum(0) / total
        return out

    def scalars(self, prefix: str) -> dict[str, float]:
        """Loggable numbers: per task and router, each expert's share and the usage entropy (nats)."""
        logs: dict[str, float] = {}
        for task, routers in self.usage().items():
            for router, frac in routers.items():
                for e, v in enumerate(frac):
                    logs[f"{prefix}/{task}/{router}/expert{e}"] = float(v)
                nz = frac[frac > 0]
                logs[f"{prefix}/{task}/{router}/entropy"] = float(-(nz * np.log(nz)).sum())
        return logs

    def to_json(self) -> dict[str, Any]:
        """``{task: {router: {"per_step": [[count per expert] per step], "usage": [share per expert]}}}``."""
        usage = self.usage()
        out: dict[str, Any] = {}
        for task, routers in self.counts.items():
            for router, arr in routers.items():
                steps = int(np.flatnonzero(arr.sum(1)).max() + 1) if arr.any() else 0
                out.setdefault(task, {})[router] = {
                    "per_step": arr[:steps].tolist(),
                    "usage": usage.get(task, {}).get(router, np.zeros(arr.shape[1])).tolist(),
                }
        return out


__all__ = ["RoutingStats"]
