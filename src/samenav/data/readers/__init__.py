"""Readers of the seven tasks' annotation files (real DUET / HAMT / ScaleVLN / SAME data or the procedural world).

``read_episodes(task, split, layout)`` is the one entry point: it finds the file in the ``DataLayout``, reads it
with the task's reader and returns ``Episode``s. With ``graphs`` (scan -> NavGraph, e.g. a
``sim.graph.Connectivity``) every scan and viewpoint an episode names is checked; a missing one is an error.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from samenav.data.episode import TASKS, Episode
from samenav.data.layout import DataLayout
from samenav.data.readers._base import Context
from samenav.data.readers.cvdn import read_cvdn
from samenav.data.readers.objnav import read_objnav
from samenav.data.readers.r2r import read_r2r
from samenav.data.readers.r2r_ce import read_r2r_ce
from samenav.data.readers.reverie import read_reverie, reverie_obj2vps
from samenav.data.readers.rxr import read_rxr
from samenav.data.readers.scalevln import read_scalevln
from samenav.data.readers.soon import read_soon
from samenav.data.tokenizer import BertTokenizer

__all__ = ["MAX_TOKENS", "read_episodes", "reverie_obj2vps"]

# Instruction budget per task, [CLS] and [SEP] included (DUET / HAMT / SAME defaults, docs/formats.md).
MAX_TOKENS: Mapping[str, int] = {
    "r2r": 200,
    "rxr_en": 250,
    "reverie": 200,
    "cvdn": 100,
    "soon": 100,
    "objnav": 200,
    "r2r_ce": 200,
    "scalevln": 200,
}


def read_episodes(
    task: str,
    split: str,
    layout: DataLayout | str | Path,
    *,
    annotations: str | Path | None = None,
    bboxes: str | Path | None = None,
    graphs: Mapping[str, Any] | None = None,
    tokenizer: BertTokenizer | None = None,
    max_tokens: int | None = None,
    limit: int | None = None,
) -> list[Episode]:
    """Episodes of ``task`` / ``split``.

    Args:
        task: one of ``TASKS``.
        split: the split name in the file names (``train``, ``val_seen``, ``val_unseen``, ``test``, ...).
        layout: a ``DataLayout`` or a data root laid out like DUET's ``datasets/``.
        annotations: read this file (a folder for ObjectNav) instead of the layout's.
        bboxes: REVERIE ``BBoxes.json`` instead of the layout's.
        graphs: scan -> graph with ``.index`` (viewpoint -> node); validates episodes, and is needed where a
            reference path is recomputed (CVDN planner paths, long ObjectNav training demonstrations).
        tokenizer: for tasks whose files hold raw text (default: bert-base-uncased).
        max_tokens: instruction budget instead of ``MAX_TOKENS[task]``.
        limit: read only the first ``limit`` records of each file (a format check: ``samenav.data.check``).
    """
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    if not isinstance(layout, DataLayout):
        layout = DataLayout(Path(layout))
    path = Path(annotations) if annotations is not None else layout.annotations(task, split)
    budget = max_tokens if max_tokens is not None else MAX_TOKENS[task]
    if budget < 2:
        raise ValueError(f"max_tokens must leave room for [CLS] and [SEP], got {budget}")
    ctx = Context(task=task, split=split, graphs=graphs, max_tokens=budget, _tokenizer=tokenizer, limit=limit)
    if task == "r2r":
        return read_r2r(path, ctx)
    if task == "reverie":
        return read_reverie(path, ctx, Path(bboxes) if bboxes is not None else layout.path("reverie_bboxes"))
    if task == "soon":
        return read_soon(path, ctx)
    if task == "cvdn":
        return read_cvdn(path, ctx)
    if task == "rxr_en":
        return read_rxr(path, ctx)
    if task == "objnav":
        return read_objnav(path, ctx)
    if task == "r2r_ce":
        return read_r2r_ce(path, ctx, layout.connectivity)
    return read_scalevln(path, ctx)
