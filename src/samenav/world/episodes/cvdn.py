"""CVDN / NDH records: dialog games cut into one navigation-from-dialog-history instance per question.

A game picks a target object; its room is the goal room (``end_panos`` = the room's viewpoints) and only the
category is given ("The goal room contains a plant."). The navigator walks the shortest path from a start 5-18
edges away and asks every 3-6 steps; the oracle answers by describing the planner path (the next <= 5 steps toward
the goal) with the fine-grained leg clauses. Instance k starts where question k was asked, with turns 0..k as its
dialog history; its ``planner_path`` is what the oracle saw and its ``player_path`` what the navigator then walked.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from samenav.world.episodes.common import HouseContext, random_heading
from samenav.world.episodes.reverie import target_pool
from samenav.world.language.dialog import answer, question

GAME_EDGES = (5, 18)
ASK_EVERY = (3, 6)
PLANNER_EDGES = 5


def _goal_room_vps(ctx: HouseContext, room: int) -> list[int]:
    return [int(v) for v in np.flatnonzero(ctx.house.vp_room == room)]


def cvdn_records(ctx: HouseContext, count: int, split: str, next_id: int, game_base: int) -> list[dict[str, Any]]:
    """About ``count`` NDH instances (whole games, so up to a game's turns more); ids from ``next_id``."""
    rng = ctx.rng("cvdn", split)
    g, house, desc = ctx.graph, ctx.house, ctx.describer
    pool = [o for o in target_pool(ctx) if house.rooms[o.room].rtype not in ("hallway", "stairs")]
    out: list[dict[str, Any]] = []
    games = 0
    for _ in range(count * 4):
        if len(out) >= count or not pool:
            break
        target = pool[int(rng.integers(len(pool)))]
        ends = _goal_room_vps(ctx, target.room)
        hops = g.hops[:, ends].min(axis=1)
        starts = np.flatnonzero((hops >= GAME_EDGES[0]) & (hops <= GAME_EDGES[1]))
        if len(starts) == 0:
            continue
        s = int(starts[int(rng.integers(len(starts)))])
        player = g.path(s, ends[int(np.argmin(g.dist[s, ends]))])
        asks = [0]
        while True:
            nxt = asks[-1] + int(rng.integers(ASK_EVERY[0], ASK_EVERY[1] + 1))
            if nxt >= len(player) - 1:
                break
            asks.append(nxt)
        name = target.name
        goal_room = house.rooms[target.room].name
        heading0 = random_heading(rng)
        turns: list[dict[str, Any]] = []
        game = game_base + games
        games += 1
        for k, i in enumerate(asks):
            here = player[i]
            heading = heading0 if i == 0 else desc.edge_heading(player[i - 1], here)
            planner = g.path(here, ends[int(np.argmin(g.dist[here, ends]))])[: PLANNER_EDGES + 1]
            reached = planner[-1] in ends
            turns.append({"nav_idx": i, "role": "navigator", "message": question(desc, here, heading, name, rng)})
            turns.append({"nav_idx": i, "role": "oracle",
                          "message": answer(desc, planner, heading, name, goal_room, reached, rng)})  # fmt: skip
            stop = asks[k + 1] if k + 1 < len(asks) else len(player) - 1
            out.append({
                "inst_idx": next_id + len(out), "game_idx": game, "scan": house.scan, "target": name,
                "start_pano": {"heading": round(heading, 4), "elevation": 0.0, "pano": ctx.vp(here)},
                "nav_camera": [], "dialog_history": [dict(t) for t in turns],
                "nav_history": ctx.vps(player[: i + 1]), "end_panos": ctx.vps(ends),
                "player_path": ctx.vps(player[i : stop + 1]), "planner_path": ctx.vps(planner),
            })  # fmt: skip
    return out
