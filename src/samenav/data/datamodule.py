"""LightningDataModule for multi-task navigation: episodes per task and split, the step-derived task schedule,
and the navigation world (graphs, feature stores, environments) that rollouts run in.

Where the environment lives: here, in ``NavResources``, not in the LightningModule. Training and validation
rollouts need the same graphs and feature files the episodes were validated against, and the evaluation command
uses the same object without a Trainer. Resources are built in ``setup()``, which Lightning calls in every process
(after ``ddp_spawn`` spawned them), and the HDF5 stores open their file lazily on first read in the reading
process, so nothing holding a file handle is ever pickled or forked.

Dataloaders only move lists of ``Episode`` objects (cheap, no I/O), so ``num_workers`` may be anything; the rollouts
read features in the training process.

The procedural world is a data source one layer up (``samenav.world``), so it is handed in, never imported: a
``WorldSource`` (the commands pass ``samenav.world.source.ProceduralWorld()``) generates a missing embedded world
and rebuilds a generated world's houses for the continuous tasks.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import lightning as L
import numpy as np
from torch.utils.data import DataLoader

from samenav.data.episode import Episode
from samenav.data.layout import DataLayout, resolve_layout
from samenav.data.sampler import MultiTaskBatches, StepSampler, collate_episodes
from samenav.tasks import CONTINUOUS_TASKS, OBJECT_TASKS, SPLITS, TASKS, TRAIN_ONLY_TASKS

log = logging.getLogger(__name__)

# Views of the task registry (samenav.tasks): the continuous tasks are evaluated only, the augmentation has no
# validation splits, the grounding tasks read object features.
EVAL_ONLY_TASKS = CONTINUOUS_TASKS


class WorldSource(Protocol):
    """What a generated data source gives the datamodule (``samenav.world.source.ProceduralWorld`` is one)."""

    def ensure(self, root: Path, preset: str, seed: int, layout: DataLayout) -> Path:
        """Generate the world ``preset`` / ``seed`` into ``root`` in ``layout`` unless it is there; return ``root``."""
        ...

    def continuous_available(self, root: Path, files: Iterable[Path]) -> bool:
        """Whether ``root``'s houses can be rebuilt and it holds any of a continuous task's ``files``."""
        ...

    def continuous(self, root: Path, graphs: Mapping[str, Any]) -> Any:
        """The ``sim.continuous.ContinuousWorld`` of ``root``: its houses, checked against ``graphs``."""
        ...


class NavResources:
    """The world the agent acts in: ``Connectivity``, view/object feature stores and the batched env.

    ``world``: the source that rebuilds a generated world's houses for the continuous tasks (None: none here).
    """

    def __init__(self, layout: DataLayout, *, angle_feat_size: int = 4, cache_size: int = 4096,
                 world: WorldSource | None = None) -> None:  # fmt: skip
        self.layout = layout
        self.world = world
        self.angle_feat_size = angle_feat_size
        self.cache_size = cache_size
        self._graphs: Any = None
        self._views: Any = None
        self._objects: dict[str, Any] = {}
        self._env: Any = None
        self._continuous: Any = None
        self._ce_env: Any = None

    @property
    def continuous_world(self) -> Any:
        """House geometry of the continuous tasks (R2R-CE), rebuilt from a generated world's ``world.json``."""
        if self._continuous is None:
            if self.world is None:
                from samenav.errors import ConfigError

                raise ConfigError(f"{self.layout.root}: the continuous tasks need a world source that rebuilds its "
                                  "houses (NavDataModule(world=samenav.world.source.ProceduralWorld()))")  # fmt: skip
            self._continuous = self.world.continuous(self.layout.root, self.graphs)
        return self._continuous

    @property
    def graphs(self) -> Any:
        if self._graphs is None:
            from samenav.sim.graph import Connectivity

            self._graphs = Connectivity.load(self.layout.connectivity)
        return self._graphs

    @property
    def views(self) -> Any:
        if self._views is None:
            from samenav.sim.features import FeatureStore

            self._views = FeatureStore(self.layout.path("view_features"), cache_size=self.cache_size)
        return self._views

    def objects(self) -> dict[str, Any]:
        """Object stores of the grounding tasks (REVERIE, SOON) whose feature file exists, keyed by task."""
        if not self._objects:
            from samenav.sim.features import ObjectStore

            for task in OBJECT_TASKS:
                path = self.layout.object_features(task)
                if path is not None and path.exists():  # a file (HDF5) or an LMDB folder
                    self._objects[task] = ObjectStore(path, cache_size=self.cache_size)
        return self._objects

    def env(self, task: str | None = None) -> Any:
        """The ``NavBatchEnv`` (one for all tasks: it picks the object store by episode task); R2R-CE gets the
        continuous ``ContinuousNavEnv`` (waypoint predictor + controller)."""
        if task in EVAL_ONLY_TASKS:
            if self._ce_env is None:
                from samenav.sim.continuous import ContinuousNavEnv

                self._ce_env = ContinuousNavEnv(self.continuous_world, self.views,
                                                angle_feat_size=self.angle_feat_size)  # fmt: skip
            return self._ce_env
        if self._env is None:
            from samenav.sim.env import NavBatchEnv

            self._env = NavBatchEnv(self.graphs, self.views, objects=self.objects(),
                                    angle_feat_size=self.angle_feat_size)
        return self._env

    def __getstate__(self) -> dict[str, Any]:
        # spawned processes rebuild graphs and envs themselves (stores reopen their files lazily anyway)
        return {**self.__dict__, "_graphs": None, "_views": None, "_objects": {}, "_env": None,
                "_continuous": None, "_ce_env": None}


def _names(tasks: Sequence[str] | str) -> list[str]:
    return [tasks] if isinstance(tasks, str) else [str(t) for t in tasks]


def task_ratios(tasks: Mapping[str, float] | Sequence[str] | str) -> dict[str, float]:
    """``{task: ratio}`` from a mapping, a list of names (equal ratios) or one name."""
    if isinstance(tasks, Mapping):
        return {str(k): float(v) for k, v in tasks.items()}
    return dict.fromkeys(_names(tasks), 1.0)


def default_val_tasks(train_tasks: Mapping[str, float]) -> list[str]:
    """The training tasks that have validation splits (ScaleVLN-style augmentation has none)."""
    return [t for t, r in train_tasks.items() if r > 0 and t not in TRAIN_ONLY_TASKS]


def blind_episode(ep: Episode, cls_id: int, sep_id: int) -> Episode:
    """The language-blind control: the instruction becomes ``[CLS] [SEP]``."""
    return dataclasses.replace(ep, instruction="", instr_encoding=(cls_id, sep_id))


def subsample(episodes: Sequence[Episode], n: int | None, seed: int) -> list[Episode]:
    """A seeded subset of ``n`` episodes (all of them when ``n`` is None or larger), kept in file order."""
    if n is None or n >= len(episodes):
        return list(episodes)
    keep = np.sort(np.random.default_rng([seed, 7]).choice(len(episodes), size=n, replace=False))
    return [episodes[i] for i in keep]


class NavDataModule(L.LightningDataModule):
    """Episodes per task and split, the multi-task training schedule and validation loaders.

    Args:
        root: a DUET-style data root (``DataLayout``) the user already has; it must exist. None = the embedded
            procedural world in ``world_dir``.
        train_tasks: task -> sampling ratio (0 drops a task); a list of names (or one name) = equal ratios.
        val_tasks: tasks validated during training and evaluated at the end; None = the training tasks that have
            validation splits.
        world_dir: where the embedded world ``world_preset`` / ``world_seed`` lives; generated on first use.
        generate: generate the world into the data folder when it is missing; default: only for the embedded world.
        world: the ``WorldSource`` that generates the world and rebuilds its houses for the continuous tasks (the
            commands pass ``samenav.world.source.ProceduralWorld()``); None = no generation, no continuous tasks.
        val_splits: splits validated during training (``val_seen``, ``val_unseen``).
        eval_splits: splits of the final evaluation (``test`` adds submission files).
        batch_size: per-rank training batch; the global batch is ``batch_size * world_size``.
        val_batch_size: per-rank evaluation batch.
        val_max_episodes: cap per task and split for validation during training (None = all); the final
            evaluation always uses every episode.
        batching: ``sequential`` (one task per batch) or ``mix`` (tasks mixed inside a batch).
        blind: replace every instruction by ``[CLS] [SEP]``.
        seed: the run's seed; the training schedule is a function of (seed, step, rank).
    """

    def __init__(
        self,
        root: str | Path | None = None,
        train_tasks: Mapping[str, float] | Sequence[str] | str = ("r2r",),
        val_tasks: Sequence[str] | str | None = None,
        *,
        world_dir: str | Path | None = None,
        val_splits: Sequence[str] = ("val_seen", "val_unseen"),
        eval_splits: Sequence[str] = ("val_seen", "val_unseen", "test"),
        batch_size: int = 16,
        val_batch_size: int = 32,
        val_max_episodes: int | None = None,
        num_workers: int = 0,
        batching: str = "sequential",
        blind: bool = False,
        seed: int = 0,
        generate: bool | None = None,
        world_preset: str = "tiny",
        world_seed: int = 0,
        angle_feat_size: int = 4,
        feature_cache_size: int = 4096,
        layout: Mapping[str, str] | None = None,
        world: WorldSource | None = None,
    ) -> None:
        super().__init__()
        if root is None and world_dir is None:
            from samenav.errors import ConfigError

            raise ConfigError("data: set data.root (a DUET-style data folder) or data.world_dir (the embedded world)")
        self.root = Path(root if root is not None else world_dir).expanduser()  # type: ignore[arg-type]
        self.train_tasks = task_ratios(train_tasks)
        self.val_tasks = default_val_tasks(self.train_tasks) if val_tasks is None else _names(val_tasks)
        self.val_splits, self.eval_splits = list(val_splits), list(eval_splits)
        self.batch_size, self.val_batch_size = int(batch_size), int(val_batch_size)
        self.val_max_episodes = val_max_episodes
        self.num_workers = int(num_workers)
        self.batching, self.blind, self.seed = batching, bool(blind), int(seed)
        # the embedded world is generated on first use; a user's own data root never is
        self.generate = root is None if generate is None else bool(generate)
        self.world_preset, self.world_seed = world_preset, int(world_seed)
        self.world = world
        try:
            self.layout = resolve_layout(self.root, layout)
        except ValueError as err:
            from samenav.errors import ConfigError

            raise ConfigError(str(err)) from None
        self.resources = NavResources(self.layout, angle_feat_size=angle_feat_size, cache_size=feature_cache_size,
                                      world=world)  # fmt: skip
        self.validate_config()
        self.train_episodes: dict[str, list[Episode]] = {}
        self.val_sets: list[tuple[str, str, list[Episode]]] = []
        self._train_set: MultiTaskBatches | None = None
        self._cache: dict[tuple[str, str], list[Episode]] = {}

    # -- configuration ---------------------------------------------------------------------------------------
    def validate_config(self) -> None:
        """Fail before anything is written: unknown tasks or splits, tasks in the wrong role, bad batching."""
        from samenav.errors import ConfigError

        valid = ", ".join(TASKS)
        for task in [*self.train_tasks, *self.val_tasks]:
            if task not in TASKS:
                raise ConfigError(f"unknown task {task!r}; valid tasks: {valid}")
        for task in self.train_tasks:
            if task in EVAL_ONLY_TASKS and self.train_tasks[task] > 0:
                raise ConfigError(f"task {task!r} is evaluation-only (continuous environment); remove it from "
                                  "data.train_tasks")
        for task in self.val_tasks:
            if task in TRAIN_ONLY_TASKS:
                raise ConfigError(f"task {task!r} has no validation splits; remove it from data.val_tasks")
        if any(v < 0 for v in self.train_tasks.values()) or not any(v > 0 for v in self.train_tasks.values()):
            raise ConfigError(f"data.train_tasks needs non-negative ratios with at least one > 0: {self.train_tasks}")
        known = sorted(self.layout.split_names() - {"train"}, key=lambda s: (s not in SPLITS, s))
        for split in [*self.val_splits, *self.eval_splits]:
            if split not in known:
                raise ConfigError(f"unknown evaluation split {split!r}; valid in layout {self.layout.name!r}: "
                                  f"{', '.join(known)}")  # fmt: skip
        if self.batching not in ("sequential", "mix"):
            raise ConfigError(f"data.batching must be 'sequential' or 'mix', got {self.batching!r}")
        if self.batch_size < 1 or self.val_batch_size < 1:
            raise ConfigError("data.batch_size and data.val_batch_size must be >= 1")

    @property
    def eval_tasks(self) -> list[str]:
        """Validation tasks that can be evaluated here: R2R-CE (continuous) only on a generated world, whose house
        geometry the continuous environment rebuilds; on a real data root (or with no ``world`` source) it is
        skipped with a warning."""
        world = self.world

        def available(task: str) -> bool:
            files = [self.layout.annotations(task, s) for s in self.layout.task_splits(task)]
            return world is not None and world.continuous_available(self.root, files)

        skipped = [t for t in self.val_tasks if t in EVAL_ONLY_TASKS and not available(t)]
        if skipped and not getattr(self, "_warned_eval_only", False):
            if world is None:
                log.warning("skipping %s: no world source was given to rebuild the houses of %s (the commands pass "
                            "samenav.world.source.ProceduralWorld())", ", ".join(skipped), self.root)  # fmt: skip
            else:
                log.warning("skipping %s: the continuous environment needs a generated world (world.json) holding "
                            "the task's files in %s (a world generated before the task existed: move it away to "
                            "regenerate it)", ", ".join(skipped), self.root)  # fmt: skip
            self._warned_eval_only = True
        return [t for t in self.val_tasks if t not in skipped]

    # -- data ------------------------------------------------------------------------------------------------
    def prepare_data(self) -> None:
        self.ensure_data()

    def ensure_data(self) -> Path:
        """Generate the embedded world if asked to; otherwise insist that ``root`` exists."""
        from samenav.errors import ConfigError, DataNotFoundError

        if self.generate:
            if self.world is None:
                raise ConfigError(f"data: {self.root} is to be generated but no world source was given "
                                  "(NavDataModule(world=samenav.world.source.ProceduralWorld()))")  # fmt: skip
            return self.world.ensure(self.root, self.world_preset, self.world_seed, self.layout)
        if not self.root.is_dir():
            raise DataNotFoundError(f"data root {self.root} does not exist (set data.root=... to a DUET-style data "
                                    "folder, or leave it unset to use the generated world)")
        if not self.layout.connectivity.is_dir():
            raise DataNotFoundError(f"data root {self.root} has no connectivity folder {self.layout.connectivity}")
        return self.root

    def episodes(self, task: str, split: str, *, required: bool = True) -> list[Episode]:
        """Episodes of one task and split (cached; blinded if ``blind``). Missing optional splits give []."""
        from samenav.data.readers import read_episodes
        from samenav.errors import DataNotFoundError

        key = (task, split)
        if key not in self._cache:
            path = self.layout.annotations(task, split)
            if not path.exists():
                if required:
                    raise DataNotFoundError(f"{task} {split}: annotation file {path} not found")
                log.warning("%s %s: %s not found, skipped", task, split, path)
                self._cache[key] = []
                return []
            eps = read_episodes(task, split, self.layout, graphs=self.resources.graphs)
            if self.blind:
                from samenav.data.tokenizer import default_tokenizer

                tok = default_tokenizer()
                eps = [blind_episode(ep, tok.cls_id, tok.sep_id) for ep in eps]
            self._cache[key] = list(eps)
        return self._cache[key]

    def required_files(self, stage: str | None) -> dict[str, list[str]]:
        """task -> splits this stage reads: ``train`` of every training task, the validation splits of the rest."""
        need: dict[str, list[str]] = {}
        if stage in (None, "fit"):
            for task, ratio in self.train_tasks.items():
                if ratio > 0:
                    need.setdefault(task, []).append("train")
        if stage in (None, "fit", "validate"):
            for task in self.eval_tasks:
                need.setdefault(task, []).extend(s for s in self.val_splits if s not in need.get(task, []))
        return need

    def check_data(self, stage: str | None = None) -> None:
        """``samenav.data.check`` for the files this stage needs; stops with its list of what is missing or
        malformed before anything is trained (once per stage)."""
        from samenav.data.check import check, problems
        from samenav.errors import DataNotFoundError

        checked = getattr(self, "_checked", set())
        if stage in checked:
            return
        need = self.required_files(stage)
        findings = check(self.layout, list(need), need)
        if not all(f.ok for f in findings):
            raise DataNotFoundError(
                f"data root {self.root} (layout {self.layout.name}) lacks files the run needs "
                f"(python -m samenav.data.check {self.root} layout={self.layout.name}):\n"
                f"{problems(self.layout, findings)}"
            )
        self._checked = checked | {stage}

    def setup(self, stage: str | None = None) -> None:
        self.ensure_data()
        if stage in (None, "fit", "validate"):
            self.check_data(stage)
        if stage in (None, "fit") and not self.train_episodes:
            self.train_episodes = {t: self.episodes(t, "train") for t, r in self.train_tasks.items() if r > 0}
        if stage in (None, "fit", "validate") and not self.val_sets:
            self.val_sets = [
                (split, task, subsample(self.episodes(task, split), self.val_max_episodes, self.seed))
                for split in self.val_splits
                for task in self.eval_tasks
            ]

    # -- loaders ---------------------------------------------------------------------------------------------
    def _rank_world(self) -> tuple[int, int]:
        trainer = self.trainer
        return (trainer.global_rank, trainer.world_size) if trainer is not None else (0, 1)

    def train_dataset(self, rank: int = 0, world_size: int = 1) -> MultiTaskBatches:
        return MultiTaskBatches(
            self.train_episodes,
            {t: r for t, r in self.train_tasks.items() if r > 0},
            batch_size=self.batch_size,
            seed=self.seed,
            batching=self.batching,  # type: ignore[arg-type]
            rank=rank,
            world_size=world_size,
        )

    def train_dataloader(self) -> DataLoader:
        rank, world = self._rank_world()
        self._train_set = self.train_dataset(rank, world)
        start = self.trainer.global_step if self.trainer is not None else 0  # restored before this is called
        return DataLoader(
            self._train_set,
            batch_size=None,
            sampler=StepSampler(start),
            num_workers=self.num_workers,
            collate_fn=collate_episodes,
            persistent_workers=False,
        )

    def transfer_batch_to_device(self, batch: Any, device: Any, dataloader_idx: int) -> Any:
        """Batches are lists of (frozen) Episodes; rollouts put tensors on the device step by step."""
        return batch

    def task_at(self, step: int) -> str:
        return self._train_set.task_at(step) if self._train_set is not None else "?"

    def val_dataloader(self) -> list[DataLoader]:
        rank, world = self._rank_world()
        return [
            DataLoader(
                eps[rank::world],  # type: ignore[arg-type]
                batch_size=self.val_batch_size,
                shuffle=False,
                num_workers=0,
                collate_fn=collate_episodes,
            )
            for _, _, eps in self.val_sets
        ]

    @property
    def val_keys(self) -> list[tuple[str, str]]:
        return [(split, task) for split, task, _ in self.val_sets]


__all__ = [
    "EVAL_ONLY_TASKS",
    "OBJECT_TASKS",
    "TRAIN_ONLY_TASKS",
    "NavDataModule",
    "NavResources",
    "WorldSource",
    "blind_episode",
    "default_val_tasks",
    "subsample",
    "task_ratios",
]
