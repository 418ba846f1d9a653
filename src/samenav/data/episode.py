"""The one Episode type that every task's reader produces.

Tasks differ by data, not by code paths: a REVERIE episode is an R2R episode whose goal is the set of
viewpoints that see the target object; an ObjectNav episode has one goal viewpoint per visible instance; a
CVDN episode's goal is its ``end_panos``. Task-specific annotations that only one metric needs (the SOON target
polygon, the CVDN dialog) live in ``extra``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

# Task names used in configs, metrics keys (``val_unseen/r2r/sr``) and the task embedding.
TASKS: tuple[str, ...] = ("r2r", "rxr_en", "reverie", "cvdn", "soon", "objnav", "r2r_ce", "scalevln")
TASK_IDS: Mapping[str, int] = MappingProxyType({name: i for i, name in enumerate(TASKS)})
SPLITS: tuple[str, ...] = ("train", "val_seen", "val_unseen", "test")
# Tasks whose episodes run in the continuous environment (``sim.continuous``): evaluated zero-shot, never trained on.
CONTINUOUS_TASKS: frozenset[str] = frozenset({"r2r_ce"})


def task_id(task: str) -> int:
    """Index of ``task`` in the task embedding; a clear error for unknown names."""
    try:
        return TASK_IDS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}") from None


@dataclass(frozen=True, eq=False)
class Episode:
    """One instruction-following episode on the navigation graph.

    Attributes:
        task: one of ``TASKS``.
        instr_id: the id submissions use (``f"{path_id}_{j}"`` for R2R, ``f"{path_id}_{objId}_{j}"`` for REVERIE, ...).
        scan: house id (connectivity file ``{scan}_connectivity.json``).
        start_vp: viewpoint the agent starts at.
        heading: start heading in radians (MatterSim convention: 0 faces +y, grows turning right).
        instruction: the text (for CVDN: target sentence + dialog turns).
        instr_encoding: bert-base-uncased token ids, ``[CLS] ... [SEP]``, already truncated to the task's maximum.
        path: reference path (the teacher follows it); empty where unknown (test splits).
        goal_vps: viewpoints that count as the goal (R2R: ``(path[-1],)``; REVERIE: viewpoints seeing the object;
            SOON: the bbox viewpoints; CVDN: ``end_panos``; ObjectNav: every viewpoint seeing a goal instance).
        path_id: the dataset's path / episode id, as a string.
        obj_id: target object id (REVERIE, SOON), else None.
        target: target category name (REVERIE object name, SOON object, CVDN target, ObjectNav category), else None.
        distance: the annotation's path distance in metres where the file gives one.
        extra: task-specific fields kept verbatim for metrics (SOON ``bboxes``, CVDN ``end_panos``, RxR
            ``annotator_id``/``language`` ...).
    """

    task: str
    instr_id: str
    scan: str
    start_vp: str
    heading: float
    instruction: str
    instr_encoding: tuple[int, ...]
    path: tuple[str, ...] = ()
    goal_vps: tuple[str, ...] = ()
    path_id: str = ""
    obj_id: str | None = None
    target: str | None = None
    distance: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        task_id(self.task)

    @property
    def task_id(self) -> int:
        return TASK_IDS[self.task]
