"""Object placement with room-type priors and attributes (colour, material, size).

Priors make rooms recognisable from what they contain (a bed says bedroom) the way real homes are, which is what
lets an agent use room words; attributes make instances distinguishable, so REVERIE/SOON descriptions ("the blue
cushion") pick one object among same-category distractors elsewhere in the house.
"""

from __future__ import annotations

import numpy as np

from samenav.world import catalog
from samenav.world.config import ObjectConfig
from samenav.world.house import House, ObjectInstance, Room

MIN_GAP = 0.6  # metres between object centres
REPEATABLE = frozenset({"chair", "stool", "cushion", "picture", "plant", "towel", "lamp", "seating"})


def _count(rng: np.random.Generator, room: Room, cfg: ObjectConfig) -> int:
    if room.rtype == "stairs":
        return int(rng.integers(0, 2))
    if room.rtype == "hallway":
        return int(np.clip(round(room.area * cfg.density * 0.5), 1, cfg.max_per_room))
    return int(np.clip(round(room.area * cfg.density * rng.uniform(0.8, 1.2)), cfg.min_per_room, cfg.max_per_room))


def _categories(rng: np.random.Generator, rtype: str, n: int) -> list[str]:
    priors = catalog.ROOM_OBJECTS.get(rtype, {})
    chosen = [c for c, w in priors.items() if w == catalog.ESSENTIAL_WEIGHT]
    optional = [c for c, w in priors.items() if w > 0]
    weights = np.array([priors[c] for c in optional], dtype=float)
    while len(chosen) < n and optional:
        c = optional[int(rng.choice(len(optional), p=weights / weights.sum()))]
        if c in chosen and c not in REPEATABLE:
            k = optional.index(c)
            optional.pop(k)
            weights = np.delete(weights, k)
            continue
        chosen.append(c)
    return chosen[: max(n, len([c for c, w in priors.items() if w == 0]))]


def _position(rng: np.random.Generator, house: House, room: Room, spec: catalog.CategorySpec,
              taken: list[np.ndarray]) -> np.ndarray | None:  # fmt: skip
    doors = [np.array(d.center) for d in house.doors if room.rid in (d.a, d.b)]
    for _ in range(20):
        if spec.against_wall:
            side = int(rng.integers(4))
            inset = 0.35
            if side in (0, 1):  # walls along x (bottom / top)
                x = rng.uniform(room.x0 + 0.5, room.x1 - 0.5)
                y = room.y0 + inset if side == 0 else room.y1 - inset
            else:
                y = rng.uniform(room.y0 + 0.5, room.y1 - 0.5)
                x = room.x0 + inset if side == 2 else room.x1 - inset
        else:
            x = rng.uniform(room.x0 + 0.6, max(room.x0 + 0.6, room.x1 - 0.6))
            y = rng.uniform(room.y0 + 0.6, max(room.y0 + 0.6, room.y1 - 0.6))
        p = np.array([x, y])
        if any(np.hypot(*(p - d)) < 0.9 for d in doors):
            continue
        if any(np.hypot(*(p - t)) < MIN_GAP for t in taken):
            continue
        return p
    return None


def place_objects(rng: np.random.Generator, house: House, cfg: ObjectConfig) -> None:
    """Fill ``house.objects`` (ids 1..K, unique per house)."""
    objects: list[ObjectInstance] = []
    for room in house.rooms:
        taken: list[np.ndarray] = []
        for category in _categories(rng, room.rtype, _count(rng, room, cfg)):
            spec = catalog.CATEGORY_SPECS[category]
            xy = _position(rng, house, room, spec, taken)
            if xy is None:
                continue
            taken.append(xy)
            scale = float(rng.uniform(0.7, 1.4))
            size = "small" if scale < 0.85 else "large" if scale > 1.2 else None
            colour = spec.colours[int(rng.integers(len(spec.colours)))]
            material = spec.materials[int(rng.integers(len(spec.materials)))]
            z = house.floor_z[room.floor] + spec.z * (scale if spec.z < 1.0 else 1.0)
            centre = np.array([xy[0], xy[1], z])
            objects.append(ObjectInstance(len(objects) + 1, category, colour, material, size, room.rid, room.floor,
                                          centre, spec.width * scale, spec.height * scale))  # fmt: skip
    house.objects = objects
