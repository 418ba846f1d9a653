"""The one Episode type that every task's reader produces (a core type: the simulator, the metrics and the world
take it as readers give it, so it sits below them all; ``samenav.data.episode`` names it too).

Tasks differ by data, not by code paths: a REVERIE episode is an R2R episode whose goal is the set of
viewpoints that see the target object; an ObjectNav episode has one goal viewpoint per visible instance; a
CVDN episode's goal is its ``end_panos``. Task-specific annotations that only one metric needs (the SOON target
polygon, the CVDN dialog) live in ``extra``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

# The task names, ids and splits are the registry's (samenav.tasks).
from samenav.tasks import CONTINUOUS_TASKS, SPLITS, TASK_IDS, TASKS, task_id

__all__ = ["CONTINUOUS_TASKS", "SPLITS", "TASKS", "TASK_IDS", "Episode", "task_id"]


@dataclass(frozen=True, eq=False)
class Episode:
    """One instruction-following episode on the navigation graph.

    Attributes:
        task: a registered task (``samenav.tasks``).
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
        return task_id(self.task)
