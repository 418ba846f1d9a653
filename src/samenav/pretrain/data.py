"""Pretraining data: the training splits of the chosen sources, one sampler per source, held-out episodes of the
training houses for the selection metric, and the MRC targets.

Built on :class:`samenav.data.datamodule.NavDataModule` (the same readers, environment and step-derived
multi-source batches). Validation and test houses never enter pretraining: every source's training episodes are
checked against the houses of every task's ``val_unseen`` and ``test`` splits before anything is trained (the
``val_seen`` houses are training houses by construction, as in R2R). The held-out set, which picks the best
checkpoint, is a seeded share of the training episodes themselves (training houses, episodes never trained on).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from samenav.data.datamodule import EVAL_ONLY_TASKS, TRAIN_ONLY_TASKS, NavDataModule
from samenav.data.episode import TASKS, Episode
from samenav.errors import ConfigError, DataNotFoundError

log = logging.getLogger(__name__)

HELDOUT = "heldout"
UNSEEN_SPLITS = ("val_unseen", "test")  # houses pretraining must never see


def split_heldout(episodes: Sequence[Episode], fraction: float, max_episodes: int | None, seed: int,
                  ) -> tuple[list[Episode], list[Episode]]:  # fmt: skip
    """(train, held out): a seeded share of the episodes set aside, at least one when there are two or more."""
    n = len(episodes)
    k = min(n - 1, max(1, round(fraction * n))) if n > 1 and fraction > 0 else 0
    if max_episodes is not None:
        k = min(k, int(max_episodes))
    held = set(np.random.default_rng([seed, 23]).choice(n, size=k, replace=False).tolist()) if k else set()
    return [e for i, e in enumerate(episodes) if i not in held], [e for i, e in enumerate(episodes) if i in held]


def check_unseen_houses(sources: Mapping[str, Sequence[Episode]], unseen: Mapping[str, str]) -> None:
    """ConfigError when a pretraining episode is set in a validation / test house (``unseen``: scan -> where)."""
    for task, episodes in sources.items():
        overlap = sorted({e.scan for e in episodes} & set(unseen))
        if overlap:
            where = ", ".join(f"{s} ({unseen[s]})" for s in overlap[:5])
            raise ConfigError(f"pretraining source {task!r} has training episodes in {len(overlap)} validation / test "
                              f"house(s): {where}; pretraining must only see training houses")


class ObjectClasses:
    """Per-object MRC targets of a generated world: its classifier (the one that writes the view targets,
    :mod:`samenav.world.writers.view_classes`) on the object features, (K, D) -> (K, C) over the same classes.
    The world builds an object's feature from its category's vocabulary vector (plus colour and material), so the
    distribution peaks at the object's category, which the world knows."""

    def __init__(self, root: Path, temperature: float) -> None:
        from samenav.world.build import read_manifest
        from samenav.world.camera import VisualVocabulary
        from samenav.world.writers.view_classes import class_names, class_vectors

        camera = read_manifest(root)["config"]["camera"]
        self.vectors = class_vectors(VisualVocabulary(int(camera["feature_dim"]), int(camera["vocab_seed"])))
        self.classes = class_names()
        self.temperature = float(temperature)

    @property
    def num_classes(self) -> int:
        return len(self.classes)

    def __call__(self, feats: np.ndarray) -> np.ndarray:
        from samenav.world.writers.view_classes import view_class_probs

        return view_class_probs(np.asarray(feats, dtype=np.float64), self.vectors, self.temperature)


class PretrainDataModule(NavDataModule):
    """``sources``: task -> mix ratio (ScaleVLN-style augmentation and the tasks' training splits).

    ``heldout_fraction`` / ``heldout_max_episodes``: the held-out share per source; ``mrc_targets``: a per-view class
    distribution file (None: a generated world's own, written on first use; a real data root must name one for MRC).
    """

    def __init__(self, sources: Mapping[str, float] | Sequence[str] | str = ("r2r",), *,
                 heldout_fraction: float = 0.05, heldout_max_episodes: int | None = 64,
                 mrc_targets: str | Path | None = None, mrc_temperature: float | None = None,
                 **kwargs: Any) -> None:  # fmt: skip
        super().__init__(train_tasks=sources, val_tasks=[], val_splits=(), eval_splits=(), **kwargs)
        if not 0.0 <= heldout_fraction < 1.0:
            raise ConfigError(f"data.heldout_fraction must be in [0, 1), got {heldout_fraction}")
        self.heldout_fraction = float(heldout_fraction)
        self.heldout_max_episodes = heldout_max_episodes
        self.mrc_targets = None if mrc_targets is None else Path(mrc_targets).expanduser()
        self.mrc_temperature = mrc_temperature
        self._view_classes: Any = None
        self._object_classes: ObjectClasses | None = None

    def validate_config(self) -> None:
        for task in self.train_tasks:  # first: the parent's messages name the training command's keys
            if task not in TASKS or task in EVAL_ONLY_TASKS:
                raise ConfigError(f"data.sources: {task!r} cannot be a pretraining source; valid: "
                                  f"{', '.join(t for t in TASKS if t not in EVAL_ONLY_TASKS)}")
        super().validate_config()

    def unseen_houses(self) -> dict[str, str]:
        """scan -> ``task split`` for every house of a ``val_unseen`` / ``test`` split in the data root."""
        out: dict[str, str] = {}
        for task in TASKS:
            if task in EVAL_ONLY_TASKS or task in TRAIN_ONLY_TASKS:
                continue
            for split in UNSEEN_SPLITS:
                for ep in self.episodes(task, split, required=False):
                    out.setdefault(ep.scan, f"{task} {split}")
        return out

    def setup(self, stage: str | None = None) -> None:
        self.ensure_data()
        if not self.train_episodes:
            sources = {t: [e for e in self.episodes(t, "train") if e.path]
                       for t, r in self.train_tasks.items() if r > 0}  # fmt: skip
            check_unseen_houses(sources, self.unseen_houses())
            self.train_episodes, held = {}, {}
            for task, eps in sources.items():
                if not eps:
                    raise DataNotFoundError(f"pretraining source {task!r}: no training episode with a reference path")
                self.train_episodes[task], held[task] = split_heldout(eps, self.heldout_fraction,
                                                                      self.heldout_max_episodes, self.seed)
            self.val_sets = [(HELDOUT, t, eps) for t, eps in held.items() if eps]

    @property
    def view_classes(self) -> Any:
        """The MRC target store, or None where there is none (a real data root without ``mrc_targets``)."""
        if self._view_classes is None:
            from samenav.sim.view_classes import ViewClassStore

            path = self.mrc_targets
            if path is None:
                from samenav.world.build import MANIFEST

                if not (self.root / MANIFEST).is_file():
                    return None
                from samenav.world.writers.view_classes import (
                    DEFAULT_TEMPERATURE,
                    VIEW_CLASSES_FILE,
                    write_view_classes,
                )

                path = self.root / VIEW_CLASSES_FILE
                if not path.is_file():
                    temperature = DEFAULT_TEMPERATURE if self.mrc_temperature is None else float(self.mrc_temperature)
                    write_view_classes(self.root, path, temperature)
            elif not path.is_file():
                raise DataNotFoundError(f"data.mrc_targets: {path} does not exist (a per-view class distribution "
                                        "file keyed like the view features)")
            self._view_classes = ViewClassStore(path, cache_size=self.resources.cache_size)
        return self._view_classes

    @property
    def object_classes(self) -> ObjectClasses | None:
        """The per-object MRC targets (``proxy.mrc_obj_mask_rate``): a generated world's own, where its view targets
        are its own too (same classes); None otherwise (real data has no per-object class file yet)."""
        from samenav.world.build import MANIFEST

        if self._object_classes is None and self.mrc_targets is None and (self.root / MANIFEST).is_file():
            from samenav.world.writers.view_classes import DEFAULT_TEMPERATURE

            temperature = DEFAULT_TEMPERATURE if self.mrc_temperature is None else float(self.mrc_temperature)
            classes = ObjectClasses(self.root, temperature)
            store = self.view_classes
            if store is not None and store.classes is not None and store.classes != classes.classes:
                raise ConfigError(f"{store.path}: its classes are not the world's classifier's; delete it to have "
                                  "it rewritten, or drop proxy.mrc_obj_mask_rate")  # fmt: skip
            self._object_classes = classes
        return self._object_classes

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_view_classes": None}


__all__ = ["HELDOUT", "UNSEEN_SPLITS", "ObjectClasses", "PretrainDataModule", "check_unseen_houses", "split_heldout"]
