"""REVERIE (``REVERIE_{split}_enc.json`` + ``BBoxes.json``): remote object grounding.

Mirrors VLN-DUET ``map_nav_src/reverie/data_utils.py`` (checked in a DUET-derived copy, VLN-BEVBert): one episode
per instruction, ``instr_id = f"{path_id}_{objId}_{j}"``; records without ``objId`` (speaker augmentation) use
``path_id = id`` and ``instr_id = f"{id}_{j}"``. The goal is every viewpoint from which the target object is
visible (``obj2vps``), not only the path's end; with ``graphs``, those outside the navigation graph are dropped.
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, ID, LIST, STR, STRS, Context, Record, load_json, records
from samenav.data.readers.r2r import r2r_instructions


def _parse_bboxes(path: Path) -> tuple[dict[str, list[str]], dict[str, str]]:
    data = load_json(path)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object keyed '{{scan}}_{{viewpoint}}', got {type(data).__name__}")
    obj2vps: dict[str, list[str]] = {}
    obj2name: dict[str, str] = {}
    for key, objects in data.items():
        scan, sep, vp = key.rpartition("_")  # viewpoint ids never contain '_', scan ids may
        if not sep or not scan or not vp:
            raise ValueError(f"{path}: key {key!r}: expected '{{scan}}_{{viewpoint}}'")
        if not isinstance(objects, dict):
            raise ValueError(f"{path}: key {key!r}: expected an object keyed by objId, got {type(objects).__name__}")
        for obj_id, info in objects.items():
            rec = Record(info, path, f"{key}/{obj_id}")
            if rec.get("visible_pos", LIST):
                obj2vps.setdefault(f"{scan}_{obj_id}", []).append(vp)
            name = rec.get("name", STR, None)
            if name is not None:
                obj2name.setdefault(f"{scan}_{obj_id}", name)
    return obj2vps, obj2name


def reverie_obj2vps(bboxes_path: str | Path) -> dict[str, list[str]]:
    """``f"{scan}_{objId}"`` -> viewpoints where the object has a non-empty ``visible_pos`` (file order)."""
    return _parse_bboxes(Path(bboxes_path))[0]


def read_reverie(path: Path, ctx: Context, bboxes: Path) -> list[Episode]:
    recs = records(path, jsonl=False, limit=ctx.limit)
    obj2vps, obj2name = _parse_bboxes(bboxes) if any("objId" in r for r in recs) else ({}, {})
    episodes = []
    for rec in recs:
        obj_id = rec.get("objId", ID, None)
        if obj_id is None:
            path_id = rec.rid = rec.get("id", ID)
            prefix = path_id
        else:
            path_id = rec.get("path_id", ID)
            rec.rid = prefix = f"{path_id}_{obj_id}"
        scan = rec.get("scan", STR)
        vps = rec.get("path", STRS)
        key = f"{scan}_{obj_id}"
        if obj_id is not None and key not in obj2vps:
            raise ValueError(f"{rec.where('objId')}: object {key!r} is visible from no viewpoint in {bboxes}")
        goals = obj2vps.get(key) if obj_id is not None else None
        if goals is not None and ctx.graphs is not None:
            # BBoxes.json covers every scanned viewpoint; goals outside the navigation graph cannot be reached.
            ctx.check_vps(rec, scan, "scan", ())
            index = ctx.graphs[scan].index
            goals = [vp for vp in goals if vp in index]
            if not goals:
                raise ValueError(f"{rec.where('objId')}: object {key!r} is visible from no navigable viewpoint")
        heading = rec.get("heading", FLOAT)
        distance = rec.get("distance", FLOAT, None)
        long_instrs = rec.get("instructions_l", STRS, None)
        for j, (text, enc) in enumerate(r2r_instructions(rec)):
            extra = {"instruction_l": long_instrs[j]} if long_instrs is not None and j < len(long_instrs) else {}
            episodes.append(
                ctx.episode(
                    rec,
                    instr_id=f"{prefix}_{j}",
                    scan=scan,
                    path=vps,
                    goal_vps=goals,
                    goal_key="objId",
                    heading=heading,
                    instruction=text,
                    instr_encoding=ctx.cut(enc),
                    path_id=path_id,
                    obj_id=obj_id,
                    target=obj2name.get(key) if obj_id is not None else None,
                    distance=distance,
                    extra=extra,
                )
            )
    return episodes
