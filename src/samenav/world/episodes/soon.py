"""SOON records: a long five-part target description; the goal is every viewpoint that sees the target within 3 m.

Paths are shortest paths from a start 1-20 edges away (2-21 viewpoints, mean ~9.5 as in SOON) to the nearest goal
viewpoint. Each goal viewpoint gets a ``bboxes`` entry: the target's box, its ``pseudo_label`` (index in that
viewpoint's SOON object features and the object id) and the target polygon detection success is scored against.
SOON files carry no heading (DUET starts every episode at 1.52 rad), so none is written.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from samenav.world.camera import soon_box, target_polygon
from samenav.world.episodes.common import HouseContext
from samenav.world.episodes.reverie import target_pool
from samenav.world.language.target import soon_instruction

SOON_EDGES = (1, 20)
SOON_MEAN_EDGES = 9.5


def soon_bboxes(ctx: HouseContext, oid: int, goals: list[int], max_objects: int) -> list[dict[str, Any]]:
    out = []
    for v in goals:
        seen = ctx.camera.seen_objects(v)[:max_objects]
        idx = next((k for k, s in enumerate(seen) if s.obj.oid == oid), None)
        if idx is None:
            continue
        s = seen[idx]
        out.append({"image_id": ctx.vp(v), "obj_name": s.obj.name, "bbox": soon_box(s),
                    "pseudo_label": {"idx": idx, "obj_id": oid}, "target": target_polygon(s)})  # fmt: skip
    return out


def soon_records(ctx: HouseContext, count: int, split: str, next_id: int, per_path: int,
                 max_objects: int) -> list[dict[str, Any]]:  # fmt: skip
    rng = ctx.rng("soon", split)
    pool = target_pool(ctx)
    g = ctx.graph
    out: list[dict[str, Any]] = []
    if not pool:
        return out
    for _ in range(count * 4):
        if len(out) >= count:
            break
        target = pool[int(rng.integers(len(pool)))]
        goals = sorted(ctx.obj2vps[target.oid])
        hops = g.hops[:, goals].min(axis=1)
        want = int(np.clip(round(rng.normal(SOON_MEAN_EDGES, 4.0)), *SOON_EDGES))
        ok = (hops >= SOON_EDGES[0]) & (hops <= SOON_EDGES[1])
        if not ok.any():
            continue
        gap = np.where(ok, np.abs(hops - want), np.iinfo(np.int32).max)
        starts = np.flatnonzero(gap == gap.min())
        s = int(starts[int(rng.integers(len(starts)))])
        goal = goals[int(np.argmin(g.dist[s, goals]))]
        if (s, goal) in ctx.used_pairs:
            continue
        ctx.used_pairs.add((s, goal))
        bboxes = soon_bboxes(ctx, target.oid, goals, max_objects)
        if ctx.vp(goal) not in {b["image_id"] for b in bboxes}:
            continue
        texts = [soon_instruction(ctx.house, target, rng) for _ in range(per_path)]
        path = g.path(s, goal)
        out.append({
            "path_id": next_id + len(out), "scan": ctx.house.scan, "path": ctx.vps(path),
            "distance": ctx.distance(path), "instructions": texts,
            "instr_encodings": [{"full": ctx.encode(t["full"])} for t in texts], "bboxes": bboxes,
        })  # fmt: skip
    return out
