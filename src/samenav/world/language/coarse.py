"""REVERIE-style coarse instructions (~21 words): floor, room and a target object with attribute and relation.

They say *where* and *what*, never how: the agent has to explore toward the named room and recognise the object
(colour + category, plus a neighbouring object) among same-category distractors in other rooms.
"""

from __future__ import annotations

import numpy as np

from samenav.world import catalog
from samenav.world.house import House, ObjectInstance
from samenav.world.language import phrases

HANGING = frozenset({"picture", "mirror", "clock", "towel", "curtain", "tv_monitor"})


def relation(house: House, target: ObjectInstance, rng: np.random.Generator, max_dist: float = 2.6) -> str | None:
    """``next to the white lamp``: the nearest other object in the same room, with a vertical cue if any."""
    best = None
    for o in house.objects:
        if o.oid == target.oid or o.room != target.room or o.category == target.category:
            continue
        d = float(np.hypot(*(o.position[:2] - target.position[:2])))
        if d <= max_dist and (best is None or d < best[0]):
            best = (d, o)
    if best is None:
        return None
    other = best[1]
    ref = phrases.obj_ref(other, rng, colour_prob=0.6)
    dz = float(other.position[2] - target.position[2])
    if dz > 0.7:
        return f"below {ref}"
    if dz < -0.7:
        return f"above {ref}"
    return f"{phrases.pick(rng, ('next to', 'near', 'beside', 'by'))} {ref}"


def floor_phrase(house: House, floor: int, rng: np.random.Generator) -> str:
    if rng.random() < 0.5:
        return f"on the {catalog.FLOOR_NAMES[floor]} floor"
    return f"on level {floor + 1}"


def reverie_instruction(house: House, target: ObjectInstance, rng: np.random.Generator) -> str:
    room = house.rooms[target.room]
    spec = catalog.CATEGORY_SPECS[target.category]
    what = "the " + target.phrase(colour=True, material=bool(rng.random() < 0.4), size=bool(rng.random() < 0.3))
    if target.category in HANGING and rng.random() < 0.5:
        what += " on the wall"
    rel = relation(house, target, rng)
    if rel:
        what += f" that is {rel}" if rng.random() < 0.5 else f" {rel}"
    where = f"the {room.name} {floor_phrase(house, target.floor, rng)}"
    verb = spec.verb
    forms = (
        f"Go to {where} and {verb} {what}",
        f"Walk to {where} and {verb} {what}",
        f"Please go to {where} and {verb} {what}",
        f"{verb.capitalize()} {what} in {where}",
        f"In {where}, {verb} {what}",
        f"Head to {where} and {verb} {what} there",
        f"Go to {where}, find {what} and {verb} it",
        f"There is {what} in {where}, please {verb} it",
    )
    return phrases.sentence(phrases.pick(rng, forms))
