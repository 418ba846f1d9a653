"""Readers of the tasks' annotation files (real DUET / HAMT / ScaleVLN / SAME data or the procedural world).

``read_episodes(task, split, layout)`` is the one entry point: it finds the file in the ``DataLayout``, reads it
with the task's reader and returns ``Episode``s. With ``graphs`` (scan -> NavGraph, e.g. a
``sim.graph.Connectivity``) every scan and viewpoint an episode names is checked; a missing one is an error.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from samenav.data.episode import Episode
from samenav.data.layout import DataLayout
from samenav.data.readers._base import Context
from samenav.data.readers.reverie import reverie_obj2vps
from samenav.data.tokenizer import BertTokenizer
from samenav.tasks import MAX_TOKENS, get_task, resolve

__all__ = ["MAX_TOKENS", "read_episodes", "reverie_obj2vps"]


def read_episodes(
    task: str,
    split: str,
    layout: DataLayout | str | Path,
    *,
    annotations: str | Path | None = None,
    bboxes: str | Path | None = None,
    files: Mapping[str, str | Path] | None = None,
    graphs: Mapping[str, Any] | None = None,
    tokenizer: BertTokenizer | None = None,
    max_tokens: int | None = None,
    limit: int | None = None,
) -> list[Episode]:
    """Episodes of ``task`` / ``split``, read by the task's reader (``TaskSpec.reader``).

    Args:
        task: a registered task (``samenav.tasks``).
        split: the split name in the file names (``train``, ``val_seen``, ``val_unseen``, ``test``, ...).
        layout: a ``DataLayout`` or a data root laid out like DUET's ``datasets/``.
        annotations: read this file (a folder for ObjectNav) instead of the layout's.
        bboxes: REVERIE ``BBoxes.json`` instead of the layout's (``files={"bboxes": ...}``).
        files: reader keyword -> file, instead of the layout's (``TaskSpec.reader_files``).
        graphs: scan -> graph with ``.index`` (viewpoint -> node); validates episodes, and is needed where a
            reference path is recomputed (CVDN planner paths, long ObjectNav training demonstrations).
        tokenizer: for tasks whose files hold raw text (default: bert-base-uncased).
        max_tokens: instruction budget instead of the task's (``TaskSpec.max_tokens``).
        limit: read only the first ``limit`` records of each file (a format check: ``samenav.data.check``).
    """
    spec = get_task(task)
    if not isinstance(layout, DataLayout):
        layout = DataLayout(Path(layout))
    given = dict(files or {})
    if bboxes is not None:
        given["bboxes"] = bboxes
    for key in given:
        if key not in spec.reader_files:
            known = ", ".join(spec.reader_files) or "none"
            raise ValueError(f"{task}: its reader takes no file {key!r} (it takes: {known})")
    path = Path(annotations) if annotations is not None else layout.annotations(task, split)
    budget = max_tokens if max_tokens is not None else spec.max_tokens
    if budget < 2:
        raise ValueError(f"max_tokens must leave room for [CLS] and [SEP], got {budget}")
    ctx = Context(task=task, split=split, graphs=graphs, max_tokens=budget, _tokenizer=tokenizer, limit=limit)
    extra = {kw: Path(given[kw]) if kw in given else layout.path(key) for kw, key in spec.reader_files.items()}
    return resolve(spec.reader)(path, ctx, **extra)
