"""SOON-style long target descriptions (~47 words) in five parts: attribute, relation, region, nearby region, full.

The target is described by what it is and what surrounds it (objects, its room, the rooms next door), from no
particular start, so the agent must search the house for a region that matches and then the object in it.
"""

from __future__ import annotations

import numpy as np

from samenav.world import catalog
from samenav.world.house import House, ObjectInstance
from samenav.world.language import phrases


def _room_objects(house: House, target: ObjectInstance, k: int) -> list[ObjectInstance]:
    """Other big objects of the target's room, largest first (what makes the room recognisable)."""
    others = [o for o in house.objects
              if o.room == target.room and o.oid != target.oid and o.category != target.category]  # fmt: skip
    others.sort(key=lambda o: (-o.width * o.height, o.oid))
    return others[:k]


def _near_objects(house: House, target: ObjectInstance, k: int) -> list[ObjectInstance]:
    others = [o for o in house.objects if o.room == target.room and o.oid != target.oid]
    others.sort(key=lambda o: (float(np.hypot(*(o.position[:2] - target.position[:2]))), o.oid))
    return others[:k]


def _and(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def soon_instruction(house: House, target: ObjectInstance, rng: np.random.Generator) -> dict[str, str]:
    room = house.rooms[target.room]
    attr_words = target.phrase(colour=True, material=True, size=True)
    attribute = f"it is a {attr_words}"
    near = _near_objects(house, target, 2)
    refs = ["the " + o.phrase(colour=bool(rng.random() < 0.7)) for o in near]
    relation = f"it is close to {_and(refs)}" if near else ""
    floor = catalog.FLOOR_NAMES[target.floor]
    room_objs = _room_objects(house, target, 2)
    region = f"it is in the {room.name} on the {floor} floor"
    if room_objs:
        region += f", which has {_and(['a ' + o.name for o in room_objs])}"
    neighbours = []
    for d in house.doors:
        other = d.b if d.a == room.rid else d.a if d.b == room.rid else None
        if other is not None and house.rooms[other].name not in neighbours:
            neighbours.append(house.rooms[other].name)
    nearby = f"the {room.name} is next to the {_and(neighbours[:2])}" if neighbours else ""
    opener = phrases.pick(rng, ("I am looking for", "Please find", "I want to find", "Go and find"))
    full_parts = [f"{opener} a {attr_words}"]
    if relation:
        full_parts.append(relation)
    full_parts.append(region)
    if nearby:
        full_parts.append(nearby)
    return {
        "attribute": phrases.sentence(attribute),
        "relation": phrases.sentence(relation) if relation else "",
        "region": phrases.sentence(region),
        "nearby": phrases.sentence(nearby) if nearby else "",
        "full": phrases.join_sentences(full_parts),
    }
