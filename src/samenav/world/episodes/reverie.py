"""REVERIE records: a target object, described coarsely, reached by a shortest path of 3-6 edges (4-7 viewpoints) that
ends at a viewpoint seeing it within 3 m (``obj2vps``). Targets are chosen so that category + colour + room type +
floor single them out, while other same-category objects elsewhere stay as distractors.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from samenav.world.episodes.common import HouseContext, random_heading
from samenav.world.house import ObjectInstance
from samenav.world.language.coarse import reverie_instruction

REVERIE_EDGES = (3, 6)  # 4-7 viewpoints, as the paper counts steps
NOT_TARGETS = frozenset({"rug"})


def describable(ctx: HouseContext, o: ObjectInstance) -> bool:
    """No other object of the same category and colour in a room of the same type on the same floor."""
    rtype = ctx.house.rooms[o.room].rtype
    for other in ctx.house.objects:
        same = other.oid != o.oid and other.category == o.category and other.colour == o.colour
        if same and other.floor == o.floor and ctx.house.rooms[other.room].rtype == rtype:
            return False
    return True


def target_pool(ctx: HouseContext, exclude: frozenset[str] = NOT_TARGETS) -> list[ObjectInstance]:
    return [o for o in ctx.house.objects
            if o.category not in exclude and ctx.obj2vps.get(o.oid) and describable(ctx, o)]  # fmt: skip


def reverie_records(ctx: HouseContext, count: int, split: str, next_id: int, per_path: int) -> list[dict[str, Any]]:
    rng = ctx.rng("reverie", split)
    pool = target_pool(ctx)
    g = ctx.graph
    out: list[dict[str, Any]] = []
    if not pool:
        return out
    for _ in range(count * 4):
        if len(out) >= count:
            break
        target = pool[int(rng.integers(len(pool)))]
        ends = ctx.obj2vps[target.oid]
        goal = int(ends[int(rng.integers(len(ends)))])
        starts = np.flatnonzero((g.hops[:, goal] >= REVERIE_EDGES[0]) & (g.hops[:, goal] <= REVERIE_EDGES[1]))
        starts = [s for s in starts if (int(s), goal) not in ctx.used_pairs]
        if not starts:
            continue
        s = int(starts[int(rng.integers(len(starts)))])
        ctx.used_pairs.add((s, goal))
        path = g.path(s, goal)
        texts = [reverie_instruction(ctx.house, target, rng) for _ in range(per_path)]
        pid = next_id + len(out)
        out.append({
            "distance": ctx.distance(path), "scan": ctx.house.scan, "path_id": pid, "path": ctx.vps(path),
            "heading": random_heading(rng), "instructions": texts, "instructions_l": texts,
            "instr_encodings": [ctx.encode(t) for t in texts], "id": f"{pid}_{target.oid}", "objId": target.oid,
        })  # fmt: skip
    return out
