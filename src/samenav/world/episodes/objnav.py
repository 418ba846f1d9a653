"""ObjectNav scene files: category-only goals and exploratory demonstrations (~20 viewpoints, like Habitat-Web).

The goal viewpoints of a category are all viewpoints from which an instance of it is visible (within 3 m, in some
view). A demonstration wanders first, as human demonstrators do: it goes to a detour viewpoint chosen so the whole
walk has about the drawn length (15-26 viewpoints), then to the goal viewpoint nearest to it or back to the one
nearest the start. Like a person who has not noticed the object yet, it may pass other viewpoints from which an
instance is visible on the way. Training demonstrations longer than 25 viewpoints are the reader's to replace by a
shortest path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from samenav.world.catalog import OBJNAV_CATEGORIES
from samenav.world.episodes.common import HouseContext, random_heading

START_EDGES = (4, 16)
DEMO_LEN = (15, 26)


def category_goals(ctx: HouseContext) -> dict[str, list[int]]:
    """ObjectNav category -> sorted viewpoints that see an instance of it (categories with none are absent)."""
    out: dict[str, set[int]] = {}
    for o in ctx.house.objects:
        if o.category in OBJNAV_CATEGORIES and ctx.obj2vps.get(o.oid):
            out.setdefault(o.category, set()).update(ctx.obj2vps[o.oid])
    return {c: sorted(v) for c, v in sorted(out.items())}


def goal_table(ctx: HouseContext, goals: dict[str, list[int]]) -> dict[str, list[dict[str, Any]]]:
    """Element 0 of the scene file: ``{scan}.glb_{category}`` -> one entry per instance (the union in each)."""
    table: dict[str, list[dict[str, Any]]] = {}
    for category, vps in goals.items():
        union = ctx.vps(vps)
        entries = []
        for o in ctx.house.objects:
            if o.category == category and ctx.obj2vps.get(o.oid):
                entries.append({"object_id": o.oid, "object_category": category,
                                "position": [round(float(c), 4) for c in o.position],
                                "observation_viewpoint_ids": ctx.vps(sorted(ctx.obj2vps[o.oid])),
                                "all_observation_viewpoint_ids": union})  # fmt: skip
        table[f"{ctx.house.scan}.glb_{category}"] = entries
    return table


def _walks(ctx: HouseContext, s: int, w: int, goals: list[int]) -> list[list[int]]:
    """start -> detour ``w`` -> the goal viewpoint nearest to ``w`` (pressing on) or to ``s`` (coming back)."""
    g = ctx.graph
    out = g.path(s, w)
    ends = {goals[int(np.argmin(g.dist[w, goals]))], goals[int(np.argmin(g.dist[s, goals]))]}
    return [out + g.path(w, e)[1:] for e in sorted(ends)]


def demonstration(ctx: HouseContext, rng: np.random.Generator, s: int, goals: list[int], tries: int = 32) -> list[int]:
    """An exploratory walk of about a drawn length: the best of ``tries`` random detours."""
    length = int(rng.integers(DEMO_LEN[0], DEMO_LEN[1] + 1))
    goal_set = set(goals)
    others = np.array([v for v in range(ctx.house.num_viewpoints) if v not in goal_set])
    best: list[int] | None = None
    for w in rng.choice(others, size=min(tries, len(others)), replace=False):
        for walk in _walks(ctx, s, int(w), goals):
            if best is None or abs(len(walk) - length) < abs(len(best) - length):
                best = walk
    return best if best is not None else ctx.graph.path(s, goals[int(np.argmin(ctx.graph.dist[s, goals]))])


def objnav_scene(ctx: HouseContext, count: int, split: str, next_id: int) -> list[Any]:
    """The scene file's JSON list: the goal table, then ``count`` episodes (empty if no category is visible)."""
    rng = ctx.rng("objnav", split)
    goals = category_goals(ctx)
    if not goals or count <= 0:
        return []
    g = ctx.graph
    cats = list(goals)
    episodes: list[dict[str, Any]] = []
    for _ in range(count * 4):
        if len(episodes) >= count:
            break
        category = cats[int(rng.integers(len(cats)))]
        vps = goals[category]
        hops = g.hops[:, vps].min(axis=1)
        starts = np.flatnonzero((hops >= START_EDGES[0]) & (hops <= START_EDGES[1]))
        if len(starts) == 0:
            continue
        s = int(starts[int(rng.integers(len(starts)))])
        demo = demonstration(ctx, rng, s, vps)
        episodes.append({
            "episode_id": next_id + len(episodes), "scene_id": f"mp3d/{ctx.house.scan}/{ctx.house.scan}.glb",
            "goals_key": f"{ctx.house.scan}.glb_{category}", "object_category": category,
            "heading": random_heading(rng), "path": ctx.vps(demo),
        })  # fmt: skip
    if not episodes:
        return []
    return [goal_table(ctx, goals), *episodes]
