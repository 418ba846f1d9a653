"""Multi-task batch schedule: which task (or tasks) and which episodes every training step uses.

Everything is a pure function of ``(seed, global step, rank)``: no hidden iterator state. That gives three
properties at once, without storing sampler state in the checkpoint:

* every DDP rank draws the same task at the same step (they share ``seed``) and a disjoint shard of the global
  batch (``rank``);
* ``ckpt_path=last`` resumes exactly: the batch of step ``s`` is the same whether or not the run was interrupted;
* dataloader workers need no coordination (each item is computed from its step index).

Within a task, episodes are drawn without replacement from per-epoch permutations (as DUET's per-task loaders do);
the position in that stream is the number of elements of the task drawn at earlier steps, counted in chunks so that
lookup is amortised O(1).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from torch.utils.data import Dataset, Sampler

from samenav.data.episode import Episode

Batching = Literal["sequential", "mix"]
_CHUNK = 512  # steps per chunk of the task schedule
_TASK_STREAM = 0  # rng key separating the task draws from the episode permutations
_EPISODE_STREAM = 1


@dataclass
class TaskSchedule:
    """Ratio-weighted task draw per step (``sequential``: one task per batch) or per element (``mix``).

    Args:
        tasks: task names, in the order of ``ratios``.
        ratios: unnormalised sampling weights (the paper: ScaleVLN : R2R : RxR : CVDN : REVERIE : SOON : ObjectNav
            = 10:1:1:1:1:1:2).
        seed: the run's seed.
        global_batch: batch size summed over ranks (per-rank batch x world size).
        batching: ``sequential`` (every element of a step has the same task) or ``mix``.
    """

    tasks: Sequence[str]
    ratios: Sequence[float]
    seed: int
    global_batch: int
    batching: Batching = "sequential"
    _chunks: dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    _counts_before: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if len(self.tasks) != len(self.ratios) or not self.tasks:
            raise ValueError(f"tasks {list(self.tasks)} and ratios {list(self.ratios)} must be non-empty, same length")
        p = np.asarray(self.ratios, dtype=np.float64)
        if (p < 0).any() or p.sum() <= 0:
            raise ValueError(f"task ratios must be non-negative with a positive sum, got {list(self.ratios)}")
        if self.batching not in ("sequential", "mix"):
            raise ValueError(f"data.batching must be 'sequential' or 'mix', got {self.batching!r}")
        if self.global_batch < 1:
            raise ValueError(f"global batch must be >= 1, got {self.global_batch}")
        self.probs = p / p.sum()

    def _chunk(self, k: int) -> np.ndarray:
        """Task indices of steps ``[k * CHUNK, (k + 1) * CHUNK)``, shape (CHUNK, global_batch)."""
        if k not in self._chunks:
            rng = np.random.default_rng([self.seed, _TASK_STREAM, k])
            n = len(self.tasks)
            if self.batching == "sequential":
                draw = rng.choice(n, size=(_CHUNK, 1), p=self.probs)
                self._chunks[k] = np.repeat(draw, self.global_batch, axis=1)
            else:
                self._chunks[k] = rng.choice(n, size=(_CHUNK, self.global_batch), p=self.probs)
        return self._chunks[k]

    def _counts_before_chunk(self, k: int) -> np.ndarray:
        """Elements drawn per task in all chunks before ``k``."""
        if k not in self._counts_before:
            start = max((j for j in self._counts_before if j < k), default=0)
            counts = self._counts_before.get(start, np.zeros(len(self.tasks), dtype=np.int64)).copy()
            for j in range(start, k):
                counts += np.bincount(self._chunk(j).ravel(), minlength=len(self.tasks))
                self._counts_before[j + 1] = counts.copy()
            self._counts_before[k] = counts
        return self._counts_before[k]

    def task_at(self, step: int) -> str:
        """The task of ``step`` (sequential batching; for mix, the task of element 0)."""
        return self.tasks[int(self._chunk(step // _CHUNK)[step % _CHUNK, 0])]

    def assignment(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Per global-batch element of ``step``: task index and position in that task's episode stream."""
        k, r = divmod(step, _CHUNK)
        chunk = self._chunk(k)
        before = self._counts_before_chunk(k) + np.bincount(chunk[:r].ravel(), minlength=len(self.tasks))
        row = chunk[r]
        pos = np.empty(len(row), dtype=np.int64)
        seen = np.zeros(len(self.tasks), dtype=np.int64)
        for j, t in enumerate(row):  # row-major order inside the step
            pos[j] = before[t] + seen[t]
            seen[t] += 1
        return row, pos


class EpisodeStream:
    """An endless stream of one task's episode indices: concatenated seeded permutations, one per epoch."""

    def __init__(self, size: int, seed: int, task_index: int) -> None:
        if size < 1:
            raise ValueError("a training task needs at least one episode")
        self.size, self.seed, self.task_index = size, seed, task_index
        self._perms: dict[int, np.ndarray] = {}

    def _perm(self, epoch: int) -> np.ndarray:
        if epoch not in self._perms:
            if len(self._perms) > 4:  # bounded: only recent epochs are ever asked for
                self._perms.pop(min(self._perms))
            rng = np.random.default_rng([self.seed, _EPISODE_STREAM, self.task_index, epoch])
            self._perms[epoch] = rng.permutation(self.size)
        return self._perms[epoch]

    def __getitem__(self, position: int) -> int:
        epoch, offset = divmod(int(position), self.size)
        return int(self._perm(epoch)[offset])


class MultiTaskBatches(Dataset):
    """Map-style dataset whose item ``step`` is this rank's list of Episodes for that global step.

    Use it with ``StepSampler`` and ``batch_size=None`` (the item already is the batch). It holds only Episodes (no
    HDF5 handles), so forked or spawned dataloader workers are safe.
    """

    def __init__(
        self,
        episodes: Mapping[str, Sequence[Episode]],
        ratios: Mapping[str, float],
        *,
        batch_size: int,
        seed: int,
        batching: Batching = "sequential",
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        tasks = [t for t in ratios if ratios[t] > 0]
        missing = [t for t in tasks if not episodes.get(t)]
        if missing:
            raise ValueError(f"no training episodes for task(s) {missing} (ratios {dict(ratios)})")
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside world size {world_size}")
        self.tasks = tasks
        self.episodes = {t: list(episodes[t]) for t in tasks}
        self.batch_size, self.rank, self.world_size = batch_size, rank, world_size
        self.schedule = TaskSchedule(tasks, [ratios[t] for t in tasks], seed, batch_size * world_size, batching)
        self.streams = [EpisodeStream(len(self.episodes[t]), seed, i) for i, t in enumerate(tasks)]

    def __getitem__(self, step: int) -> list[Episode]:
        task_idx, pos = self.schedule.assignment(int(step))
        lo = self.rank * self.batch_size
        shard = range(lo, lo + self.batch_size)
        return [self.episodes[self.tasks[task_idx[j]]][self.streams[task_idx[j]][pos[j]]] for j in shard]

    def task_at(self, step: int) -> str:
        return self.schedule.task_at(step)


class StepSampler(Sampler[int]):
    """Yields global step indices from ``start`` on; set ``start`` to the trainer's global step before iterating.

    It has no length on purpose: Lightning then treats the loader as endless and ``trainer.max_steps`` ends training,
    so a resumed run never "finishes an epoch" early.
    """

    def __init__(self, start: int = 0, stop: int | None = None) -> None:
        self.start, self.stop = start, stop

    def __iter__(self) -> Iterator[int]:
        step = self.start
        while self.stop is None or step < self.stop:
            yield step
            step += 1


def collate_episodes(batch: list[Episode]) -> list[Episode]:
    """Batches stay lists of Episodes: rollouts build tensors step by step from the environment."""
    return list(batch)


__all__ = ["EpisodeStream", "MultiTaskBatches", "StepSampler", "TaskSchedule", "collate_episodes"]
