"""The tasks, declared once: one ``TaskSpec`` per task in one ordered registry that every other module reads.

A task is data, not a code path. Its spec names the reader of its annotation files, where the layout keeps them,
its step and token budgets, what counts as its goal, whether it grounds objects, how it is scored, what its
submission entries carry, which generator of the procedural world writes its files and whether it runs in the
continuous environment. The lists other modules used to keep (``TASKS``, the object tasks, the goal-set tasks, the
step budgets, ``num_tasks``) are views of this registry, so a task registered later (``register_task``, e.g. in a
plugin or a test) is seen everywhere without editing a module. docs/extending.md walks through adding one.

This is a core module: it imports nothing from samenav, so every layer may read it. Readers, scorers and world
generators are named by ``"module:function"`` strings that their own layer resolves; nothing here imports them.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, overload

Goal = Literal["path_end", "goal_set"]
SplLength = Literal["reference", "shortest"]
Selection = Literal["spl", "goal_progress"]
# How a task's annotation file is laid out, for the world's writers (``samenav.world.writers.annotations``):
# json / jsonl: a JSON list / JSON lines; rxr: RxR guide lines (or the SAME release's JSON list, by file suffix);
# augmentation: ScaleVLN lines (or its R2R-shaped JSON list); vlnce: VLN-CE's gzipped episodes; scenes: a folder of
# one JSON per scene (ObjectNav); objectnav: Habitat's ObjectNav-v1 dataset, a gzipped split file and one gzipped
# content file per scene (ObjectNav-CE).
FileFormat = Literal["json", "jsonl", "rxr", "augmentation", "vlnce", "scenes", "objectnav"]
FILE_FORMATS: tuple[str, ...] = ("json", "jsonl", "rxr", "augmentation", "vlnce", "scenes", "objectnav")
SUBMISSION_EXTRAS: tuple[str, ...] = ("pred_obj_id", "obj_direction")
SPLITS: tuple[str, ...] = ("train", "val_seen", "val_unseen", "test")  # samenav's split names in metrics keys


@dataclass(frozen=True)
class TaskSpec:
    """Everything samenav knows about one task.

    Attributes:
        name: the name in configs, metrics keys (``val_unseen/r2r/sr``) and file names.
        embedding_id: its row of the task embedding. A continuous task may share the row of its discrete twin
            (R2R-CE could read R2R's); ``num_tasks`` is the largest id + 1.
        reader: ``"module:function"`` reading one annotation file: ``fn(path, ctx, **files)`` -> Episodes
            (``samenav.data.readers``).
        annotations: the ``DataLayout`` key of its annotation file (a folder for ``file_format="scenes"``).
        file_format: the shape of that file (:data:`FILE_FORMATS`), for the world's writers and the data check.
        max_steps_train / max_steps_eval: navigation step budgets of training and evaluation rollouts.
        max_tokens: instruction budget in word pieces, [CLS] and [SEP] included.
        goal: ``path_end`` (the expert heads for the reference path's end) or ``goal_set`` (the nearest of the
            episode's goal viewpoints).
        metrics: the scorer of ``samenav.metrics.evaluate.SCORERS`` (``continuous``: the continuous
            environment's); None = never scored (augmentation data).
        spl_length: SPL's L, ``reference`` (the reference path's length) or ``shortest`` (d(start, goal)).
        selection: its share of the checkpoint-selection score (``samenav.train.results``): ``spl``, or
            ``goal_progress`` (GP normalised by an oracle's, for a task whose SPL means little: CVDN).
        object_features: the layout key of its object-feature file: the task grounds objects.
        submission: extra fields of its submission entries: ``pred_obj_id`` (``predObjId``), ``obj_direction``
            (SOON's ``obj_heading`` / ``obj_elevation``).
        reader_files: reader keyword -> layout key of another file the reader needs (REVERIE's ``BBoxes.json``).
        world: ``"module:function"`` of its procedural-world generator (``samenav.world.build``); None = the world
            does not write it.
        world_code: the generator's random-stream id (fixed per task: the world's bytes depend on it).
        continuous: runs in the continuous environment (evaluated zero-shot, never trained on).
        val_splits: its validation splits; () = training data only (augmentation).
        paper_stats: the paper's words on its data (``samenav.world.stats`` prints them beside the measured ones).
        path: the annotation file's pattern under the data root (``{split}`` filled in) for a task whose
            ``annotations`` key no layout names (a task added after the layouts were written).
    """

    name: str
    embedding_id: int
    reader: str
    annotations: str
    file_format: FileFormat
    max_steps_train: int
    max_steps_eval: int
    max_tokens: int
    goal: Goal = "path_end"
    metrics: str | None = "path"
    spl_length: SplLength = "reference"
    selection: Selection = "spl"
    object_features: str | None = None
    submission: tuple[str, ...] = ()
    reader_files: Mapping[str, str] = field(default_factory=dict)
    world: str | None = None
    world_code: int | None = None
    continuous: bool = False
    val_splits: tuple[str, ...] = ("val_seen", "val_unseen")
    paper_stats: str = ""
    path: str | None = None

    def __post_init__(self) -> None:
        where = f"task spec {self.name!r}"
        if not self.name or not isinstance(self.name, str):
            raise ValueError(f"task spec: name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.embedding_id, int) or self.embedding_id < 0:
            raise ValueError(f"{where}: embedding_id must be an int >= 0, got {self.embedding_id!r}")
        for key in ("reader", *(["world"] if self.world is not None else [])):
            value = getattr(self, key)
            if not isinstance(value, str) or ":" not in value:
                raise ValueError(f"{where}: {key} must be 'module:function', got {value!r}")
        if self.file_format not in FILE_FORMATS:
            raise ValueError(f"{where}: file_format must be one of {', '.join(FILE_FORMATS)}, got {self.file_format!r}")
        for key in ("max_steps_train", "max_steps_eval"):
            if not isinstance(getattr(self, key), int) or getattr(self, key) < 1:
                raise ValueError(f"{where}: {key} must be an int >= 1, got {getattr(self, key)!r}")
        if not isinstance(self.max_tokens, int) or self.max_tokens < 2:
            raise ValueError(f"{where}: max_tokens must leave room for [CLS] and [SEP], got {self.max_tokens!r}")
        if self.goal not in ("path_end", "goal_set"):
            raise ValueError(f"{where}: goal must be 'path_end' or 'goal_set', got {self.goal!r}")
        if self.selection not in ("spl", "goal_progress"):
            raise ValueError(f"{where}: selection must be 'spl' or 'goal_progress', got {self.selection!r}")
        if self.spl_length not in ("reference", "shortest"):
            raise ValueError(f"{where}: spl_length must be 'reference' or 'shortest', got {self.spl_length!r}")
        for extra in self.submission:
            if extra not in SUBMISSION_EXTRAS:
                raise ValueError(f"{where}: submission extra {extra!r}; valid: {', '.join(SUBMISSION_EXTRAS)}")
        if (self.world is None) != (self.world_code is None):
            raise ValueError(f"{where}: world and world_code come together (a generator and its random stream)")
        for split in self.val_splits:
            if split not in SPLITS or split == "train":
                raise ValueError(f"{where}: val_splits names {split!r}; valid: val_seen, val_unseen, test")
        object.__setattr__(self, "submission", tuple(self.submission))
        object.__setattr__(self, "val_splits", tuple(self.val_splits))
        object.__setattr__(self, "reader_files", MappingProxyType(dict(self.reader_files)))

    @property
    def grounding(self) -> bool:
        """Whether the agent also predicts an object (REVERIE, SOON): the task has object features."""
        return self.object_features is not None

    @property
    def trainable(self) -> bool:
        """Continuous tasks are evaluated zero-shot, never trained on."""
        return not self.continuous

    def max_steps(self, train: bool) -> int:
        return self.max_steps_train if train else self.max_steps_eval


class TaskRegistry(Mapping[str, TaskSpec]):
    """Task name -> spec, in registration order (the order of ``TASKS``: tables, reports and the data check)."""

    def __init__(self) -> None:
        self._specs: dict[str, TaskSpec] = {}

    def __getitem__(self, name: str) -> TaskSpec:
        return self._specs[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def register(self, spec: TaskSpec, *, replace: bool = False) -> TaskSpec:
        """Add ``spec``. Discrete tasks have rows of their own; a continuous task may share one (its twin's)."""
        if not isinstance(spec, TaskSpec):
            raise TypeError(f"register_task takes a TaskSpec, got {type(spec).__name__}")
        if spec.name in self._specs and not replace:
            raise ValueError(f"task {spec.name!r} is registered already (replace=True to redefine it)")
        for other in self._specs.values():
            if other.name == spec.name or other.embedding_id != spec.embedding_id:
                continue
            if not (spec.continuous or other.continuous):
                raise ValueError(f"task spec {spec.name!r}: embedding_id {spec.embedding_id} is {other.name!r}'s; "
                                 "only a continuous task may share its discrete twin's row")  # fmt: skip
        if spec.world_code is not None:
            for other in self._specs.values():
                if other.name != spec.name and other.world_code == spec.world_code:
                    raise ValueError(f"task spec {spec.name!r}: world_code {spec.world_code} is {other.name!r}'s")
        self._specs[spec.name] = spec
        return spec

    def unregister(self, name: str) -> TaskSpec:
        """Remove a task (a test's or a plugin's); unknown names are an error."""
        return self._specs.pop(get_task(name).name)


REGISTRY = TaskRegistry()


def register_task(spec: TaskSpec, *, replace: bool = False) -> TaskSpec:
    """Add a task to the one registry (habitat-lab style); every view below sees it at once."""
    return REGISTRY.register(spec, replace=replace)


def unregister_task(name: str) -> TaskSpec:
    return REGISTRY.unregister(name)


def get_task(name: str) -> TaskSpec:
    """The spec of ``name``; a clear error listing the registered tasks for unknown names."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(REGISTRY)}") from None


def task_id(name: str) -> int:
    """Row of ``name`` in the task embedding."""
    return get_task(name).embedding_id


def num_tasks() -> int:
    """Rows of the task embedding: the largest embedding id + 1 (ids shared by continuous twins count once)."""
    return max((s.embedding_id for s in REGISTRY.values()), default=-1) + 1


def task_names(where: Callable[[TaskSpec], bool] | None = None) -> tuple[str, ...]:
    """Registered names (those whose spec satisfies ``where``), in registration order."""
    return tuple(n for n, s in REGISTRY.items() if where is None or where(s))


def resolve(target: str) -> Any:
    """The object a ``"module:function"`` string of a spec names (imported on first use)."""
    module, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"cannot import {target!r} ({err})") from None


# -- live views: the names other modules import; they follow the registry, so a later register_task shows -----------
class TaskNames(Sequence[str]):
    """A read-only, always current sequence of the registered task names whose spec satisfies ``where``."""

    def __init__(self, where: Callable[[TaskSpec], bool] | None = None, doc: str = "") -> None:
        self._where = where
        self.__doc__ = doc or "registered task names"

    def _names(self) -> tuple[str, ...]:
        return task_names(self._where)

    @overload
    def __getitem__(self, index: int) -> str: ...
    @overload
    def __getitem__(self, index: slice) -> tuple[str, ...]: ...
    def __getitem__(self, index: int | slice) -> str | tuple[str, ...]:
        return self._names()[index]

    def __len__(self) -> int:
        return len(self._names())

    def __contains__(self, name: object) -> bool:
        spec = REGISTRY._specs.get(name) if isinstance(name, str) else None
        return spec is not None and (self._where is None or self._where(spec))

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, TaskNames | tuple | list):
            return tuple(self) == tuple(other)
        if isinstance(other, set | frozenset):
            return set(self) == other
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"TaskNames{self._names()!r}"


class TaskTable(Mapping[str, Any]):
    """A read-only, always current mapping task -> ``value(spec)`` over the tasks whose spec satisfies ``where``."""

    def __init__(self, value: Callable[[TaskSpec], Any], where: Callable[[TaskSpec], bool] | None = None) -> None:
        self._value, self._names = value, TaskNames(where)

    def __getitem__(self, name: str) -> Any:
        if name not in self._names:
            raise KeyError(name)
        return self._value(REGISTRY[name])

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __repr__(self) -> str:
        return f"TaskTable({dict(self)!r})"


TASKS = TaskNames(doc="every registered task")
TASK_IDS = TaskTable(lambda s: s.embedding_id)
CONTINUOUS_TASKS = TaskNames(lambda s: s.continuous, "tasks of the continuous environment (evaluation only)")
TRAIN_ONLY_TASKS = TaskNames(lambda s: not s.val_splits, "tasks without validation splits (augmentation)")
GOAL_SET_TASKS = TaskNames(lambda s: s.goal == "goal_set", "tasks whose goal is a set of viewpoints")
OBJECT_TASKS = TaskNames(lambda s: s.grounding, "tasks that ground an object (have object features)")
WORLD_TASKS = TaskNames(lambda s: s.world is not None, "tasks the procedural world writes")
MAX_TOKENS = TaskTable(lambda s: s.max_tokens)
MAX_STEPS: Mapping[str, Mapping[str, int]] = MappingProxyType(
    {"train": TaskTable(lambda s: s.max_steps_train), "eval": TaskTable(lambda s: s.max_steps_eval)}
)


# -- configs derived from the registry ------------------------------------------------------------------------------
def _num_tasks_resolver() -> int:
    return num_tasks()


def register_resolvers() -> None:
    """``${samenav.num_tasks:}`` (conf/model/*.yaml): the task embedding's rows follow the registry."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("samenav.num_tasks"):
        OmegaConf.register_new_resolver("samenav.num_tasks", _num_tasks_resolver)


def step_budget_config() -> dict[str, dict[str, int]]:
    """The ``task`` config node: each task's step budgets (``task.r2r.max_steps_eval=20`` overrides one)."""
    return {n: {"max_steps_train": s.max_steps_train, "max_steps_eval": s.max_steps_eval} for n, s in REGISTRY.items()}


def register_configs() -> None:
    """Hydra's ``task: default`` group option from the registry (no YAML copy of the budgets) and the resolvers.

    Called by every place that composes a Hydra config (``samenav.cli``, ``samenav.train.config``); call it again
    after registering a task whose budgets a composed config should list.
    """
    from hydra.core.config_store import ConfigStore

    register_resolvers()
    ConfigStore.instance().store(group="task", name="default", node=step_budget_config(),
                                 provider="samenav.tasks")  # fmt: skip


# -- the tasks ------------------------------------------------------------------------------------------------------
# Budgets: DUET / HAMT / SAME defaults (docs/architecture.md, docs/formats.md). World codes: the generators' random
# streams (they fix the generated world's bytes). Paper statistics: the paper's sections 4.1 and A. The order is the
# embedding's.
_READERS = "samenav.data.readers"
_WORLD = "samenav.world.build"
for _spec in (
    TaskSpec("r2r", 0, f"{_READERS}.r2r:read_r2r", "r2r", "json", 15, 15, 200,
             world=f"{_WORLD}:r2r_generator", world_code=1,
             paper_stats="32 words, 7 steps, 10 m"),
    TaskSpec("rxr_en", 1, f"{_READERS}.rxr:read_rxr", "rxr_en", "rxr", 20, 30, 250,
             world=f"{_WORLD}:rxr_generator", world_code=2,
             paper_stats="long, non-shortest paths"),
    TaskSpec("reverie", 2, f"{_READERS}.reverie:read_reverie", "reverie", "json", 15, 15, 200, goal="goal_set",
             metrics="grounding", object_features="reverie_obj_features", submission=("pred_obj_id",),
             reader_files={"bboxes": "reverie_bboxes"}, world=f"{_WORLD}:reverie_generator", world_code=3,
             paper_stats="21 words, 4-7 steps"),
    TaskSpec("cvdn", 3, f"{_READERS}.cvdn:read_cvdn", "cvdn", "json", 15, 30, 100, goal="goal_set",
             metrics="goal_progress", spl_length="shortest", selection="goal_progress",
             world=f"{_WORLD}:cvdn_generator", world_code=5, paper_stats="dialog history"),
    TaskSpec("soon", 4, f"{_READERS}.soon:read_soon", "soon", "jsonl", 15, 20, 100, goal="goal_set",
             metrics="detection", spl_length="shortest", object_features="soon_obj_features",
             submission=("pred_obj_id", "obj_direction"), world=f"{_WORLD}:soon_generator", world_code=4,
             paper_stats="47 words, 2-21 steps (mean 9.5)"),
    TaskSpec("objnav", 5, f"{_READERS}.objnav:read_objnav", "objnav_dir", "scenes", 20, 30, 200, goal="goal_set",
             metrics="object_goal", world=f"{_WORLD}:objnav_generator", world_code=6,
             paper_stats="demos ~20 steps"),
    TaskSpec("r2r_ce", 6, f"{_READERS}.r2r_ce:read_r2r_ce", "r2r_ce", "vlnce", 20, 20, 200, metrics="continuous",
             reader_files={"connectivity": "connectivity_dir"}, continuous=True,
             world=f"{_WORLD}:r2r_ce_generator", world_code=7,
             paper_stats="R2R in continuous space"),
    TaskSpec("scalevln", 7, f"{_READERS}.scalevln:read_scalevln", "scalevln", "augmentation", 15, 15, 200,
             metrics=None, val_splits=(), world=f"{_WORLD}:scalevln_generator", world_code=8,
             paper_stats="augmentation"),
    # ObjectNav in continuous space: ObjectNav's embedding row (num_tasks stays 8), Habitat's ObjectNav-v1 files
    TaskSpec("objnav_ce", 5, f"{_READERS}.objnav_ce:read_objnav_ce", "objnav_ce", "objectnav", 20, 30, 200,
             goal="goal_set", metrics="continuous", reader_files={"connectivity": "connectivity_dir"},
             continuous=True, world="samenav.world.episodes.objnav_ce:objnav_ce_generator", world_code=9,
             path="ObjectNav_CE/{split}/{split}.json.gz", paper_stats="category goals, 500 low-level actions"),
):  # fmt: skip
    register_task(_spec)
del _spec

register_resolvers()  # on import: any code that resolves a model config node has the resolver

__all__ = [
    "CONTINUOUS_TASKS",
    "FILE_FORMATS",
    "GOAL_SET_TASKS",
    "MAX_STEPS",
    "MAX_TOKENS",
    "OBJECT_TASKS",
    "REGISTRY",
    "SPLITS",
    "TASKS",
    "TASK_IDS",
    "TRAIN_ONLY_TASKS",
    "WORLD_TASKS",
    "TaskNames",
    "TaskRegistry",
    "TaskSpec",
    "TaskTable",
    "get_task",
    "num_tasks",
    "register_configs",
    "register_resolvers",
    "register_task",
    "resolve",
    "step_budget_config",
    "task_id",
    "task_names",
    "unregister_task",
]
