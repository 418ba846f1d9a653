"""RxR-style long instructions (~80-120 words) for non-shortest paths, in English (en-US / en-IN) or Hindi.

RxR guides describe where the follower starts facing, what passes on which side, and the final position in
detail; the generator does the same from the leg facts, so the extra length carries extra grounding rather than
filler. Hindi guides (hi-IN) exist so that the RxR-EN reader has something to filter out.
"""

from __future__ import annotations

import numpy as np

from samenav.world.language import phrases
from samenav.world.language.describe import Describer


def _start(desc: Describer, path: list[int], heading: float, rng: np.random.Generator) -> str:
    room = desc.house.room_of(path[0])
    ahead = [s for s in desc.salient(path[0], heading, max_dist=4.0) if desc.side_of(s, heading) == "ahead"]
    where = phrases.pick(rng, ("You are starting in", "You begin in", "You are standing in"))
    if ahead:
        return f"{where} {phrases.the(room)}, facing {phrases.obj_ref(ahead[0].obj, rng, 1.0)}"
    return f"{where} {phrases.the(room)}"


def _passing(desc: Describer, vps: list[int], heading: float, rng: np.random.Generator, skip: set[int]) -> str | None:
    """One object seen on a side while walking the leg."""
    for v in vps[1:-1] or vps[-1:]:
        for s in desc.salient(v, heading):
            side = desc.side_of(s, heading)
            if s.obj.oid not in skip and side in ("left", "right"):
                skip.add(s.obj.oid)
                return phrases.pick(rng, (f"you will see {phrases.obj_ref(s.obj, rng)} on your {side}",
                                          f"there is {phrases.obj_ref(s.obj, rng)} to your {side}",
                                          f"notice {phrases.obj_ref(s.obj, rng)} on the {side}"))  # fmt: skip
    return None


def rxr_instruction(desc: Describer, path: list[int], heading: float, rng: np.random.Generator) -> str:
    parts = [_start(desc, path, heading, rng)]
    used: set[int] = set()
    for leg in desc.legs(path, heading, rng):
        move = phrases.movement(leg, rng)
        turn = phrases.turn_phrase(leg.turn, rng)
        parts.append(move if turn is None else f"{turn} and {move}")
        if leg.landmark is not None and leg.landmark.obj.oid not in used:
            used.add(leg.landmark.obj.oid)
            mark = phrases.landmark(leg, rng)
            if mark:
                parts[-1] += f" {mark}"
        direction = desc.edge_heading(leg.vps[-2], leg.vps[-1])
        passing = _passing(desc, leg.vps, direction, rng, used) if rng.random() < 0.5 else None
        if passing:
            parts.append(passing)
    goal = path[-1]
    direction = desc.edge_heading(path[-2], goal)
    near = desc.salient(goal, direction, max_dist=3.0)
    parts.append(phrases.stop_phrase(near[0] if near else None, desc.house.room_of(goal), rng))
    if len(near) > 1:
        side = desc.side_of(near[1], direction)
        where = "in front of you" if side == "ahead" else "behind you" if side == "behind" else f"on your {side}"
        parts.append(f"{phrases.obj_ref(near[1].obj, rng)} should be {where}, and that is your destination")
    else:
        parts.append("that is your destination")
    return phrases.join_sentences(parts)


_HI_TURN = {"left": "बाएँ मुड़ें", "right": "दाएँ मुड़ें", "slight_left": "थोड़ा बाएँ जाएँ",
            "slight_right": "थोड़ा दाएँ जाएँ", "around": "पीछे मुड़ें", "straight": "सीधे चलें"}  # fmt: skip


def hindi_instruction(desc: Describer, path: list[int], heading: float, rng: np.random.Generator) -> str:
    """A hi-IN guide: the same leg facts, Hindi phrasing with English object and room nouns."""
    parts = []
    for leg in desc.legs(path, heading, rng):
        parts.append(_HI_TURN[leg.turn])
        if leg.end_room.rid != leg.start_room.rid:
            parts.append(f"{leg.end_room.name} में जाएँ")
        if leg.landmark is not None:
            parts.append(f"{leg.landmark.obj.name} के पास से गुजरें")
    parts.append(f"{desc.house.room_of(path[-1]).name} में रुकें")
    return "। ".join(parts) + "।"
