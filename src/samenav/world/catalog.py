"""The fixed semantic catalog of the procedural world: room types, object categories, attributes and priors.

Everything that must mean the same in every house lives here: the camera embeds these names with one seeded
visual vocabulary and the instruction generators speak them, so a word in an instruction and a direction in a
panorama refer to the same thing in seen and unseen houses alike.
"""

from __future__ import annotations

from dataclasses import dataclass

# MP3D region types used by the generator (a subset of the 30 MP3D region labels), with the text name.
ROOM_NAMES: dict[str, str] = {
    "bathroom": "bathroom",
    "bedroom": "bedroom",
    "closet": "closet",
    "dining_room": "dining room",
    "entryway": "entryway",
    "family_room": "family room",
    "hallway": "hallway",
    "kitchen": "kitchen",
    "living_room": "living room",
    "laundry_room": "laundry room",
    "lounge": "lounge",
    "office": "office",
    "stairs": "staircase",
    "toilet": "toilet room",
    "tv_room": "tv room",
    "gym": "gym",
    "library": "library",
    "bar": "bar",
}
ROOM_TYPES: tuple[str, ...] = tuple(ROOM_NAMES)

# The 21 ObjectNav goal categories (Habitat MP3D ObjectNav), then REVERIE / SOON extras.
OBJNAV_CATEGORIES: tuple[str, ...] = (
    "chair", "table", "picture", "cabinet", "cushion", "sofa", "bed", "chest_of_drawers", "plant", "sink",
    "toilet", "stool", "towel", "tv_monitor", "shower", "bathtub", "counter", "fireplace", "gym_equipment",
    "seating", "clothes",
)  # fmt: skip
EXTRA_CATEGORIES: tuple[str, ...] = (
    "lamp", "mirror", "vase", "rug", "refrigerator", "oven", "bookshelf", "desk", "clock", "curtain",
    "piano", "washing_machine", "basket", "candle", "bench",
)  # fmt: skip
CATEGORIES: tuple[str, ...] = OBJNAV_CATEGORIES + EXTRA_CATEGORIES

COLOURS: tuple[str, ...] = ("red", "blue", "green", "white", "black", "brown", "grey", "yellow", "orange", "purple")
MATERIALS: tuple[str, ...] = ("wooden", "metal", "glass", "fabric", "leather", "ceramic", "plastic", "marble")
SIZES: tuple[str, ...] = ("small", "large")


@dataclass(frozen=True)
class CategorySpec:
    """Physical size (width, height, metres), centre height above the floor, how it sits, its palettes."""

    name: str  # text name
    width: float
    height: float
    z: float  # centre height above the floor
    against_wall: bool
    colours: tuple[str, ...]
    materials: tuple[str, ...]
    verb: str  # REVERIE-style action on the object
    group: str  # super-category: correlated visual embeddings, like a real image encoder


_ALL = COLOURS
_WOOD = ("wooden",)
CATEGORY_SPECS: dict[str, CategorySpec] = {
    "chair": CategorySpec("chair", 0.5, 0.9, 0.45, False, _ALL, ("wooden", "metal", "plastic", "leather"), "move",
                          "seat"),
    "table": CategorySpec("table", 1.4, 0.75, 0.38, False, ("brown", "white", "black", "grey"),
                          ("wooden", "glass", "marble", "metal"), "wipe", "surface"),
    "picture": CategorySpec("picture", 0.8, 0.6, 1.6, True, _ALL, ("wooden", "metal"), "straighten", "decor"),
    "cabinet": CategorySpec("cabinet", 1.0, 1.2, 0.6, True, ("white", "brown", "grey", "black"),
                            ("wooden", "metal", "glass"), "open", "storage"),
    "cushion": CategorySpec("cushion", 0.45, 0.45, 0.55, False, _ALL, ("fabric", "leather"), "fluff", "soft"),
    "sofa": CategorySpec("sofa", 2.0, 0.85, 0.42, True, _ALL, ("fabric", "leather"), "vacuum", "seat"),
    "bed": CategorySpec("bed", 1.8, 0.6, 0.3, True, ("white", "blue", "grey", "brown", "red", "green"),
                        ("wooden", "fabric", "metal"), "make", "soft"),
    "chest_of_drawers": CategorySpec("chest of drawers", 1.0, 1.0, 0.5, True, ("white", "brown", "black"),
                                     _WOOD, "open", "storage"),
    "plant": CategorySpec("plant", 0.5, 1.0, 0.5, False, ("green",), ("ceramic", "plastic"), "water", "decor"),
    "sink": CategorySpec("sink", 0.6, 0.3, 0.85, True, ("white", "grey", "black"), ("ceramic", "metal", "marble"),
                         "clean", "fixture"),
    "toilet": CategorySpec("toilet", 0.45, 0.8, 0.4, True, ("white", "black"), ("ceramic",), "clean", "fixture"),
    "stool": CategorySpec("stool", 0.4, 0.7, 0.35, False, _ALL, ("wooden", "metal", "plastic"), "move", "seat"),
    "towel": CategorySpec("towel", 0.5, 0.7, 1.1, True, _ALL, ("fabric",), "fold", "soft"),
    "tv_monitor": CategorySpec("tv", 1.1, 0.65, 1.2, True, ("black", "grey"), ("plastic", "metal"), "turn off",
                               "device"),
    "shower": CategorySpec("shower", 0.9, 2.0, 1.0, True, ("white", "grey"), ("glass", "metal"), "clean", "fixture"),
    "bathtub": CategorySpec("bathtub", 1.6, 0.6, 0.3, True, ("white",), ("ceramic", "marble"), "clean", "fixture"),
    "counter": CategorySpec("counter", 2.0, 0.9, 0.45, True, ("white", "grey", "black", "brown"),
                            ("marble", "wooden", "metal"), "wipe", "surface"),
    "fireplace": CategorySpec("fireplace", 1.4, 1.1, 0.55, True, ("white", "black", "grey", "red"),
                              ("marble", "metal"), "clean", "fixture"),
    "gym_equipment": CategorySpec("exercise machine", 1.5, 1.3, 0.65, False, ("black", "grey", "red"),
                                  ("metal", "plastic"), "wipe", "device"),
    "seating": CategorySpec("armchair", 0.9, 0.9, 0.45, False, _ALL, ("fabric", "leather"), "move", "seat"),
    "clothes": CategorySpec("clothes", 0.6, 0.8, 1.0, True, _ALL, ("fabric",), "fold", "soft"),
    "lamp": CategorySpec("lamp", 0.4, 1.5, 0.75, False, ("white", "black", "yellow", "grey"), ("metal", "glass"),
                         "turn on", "device"),
    "mirror": CategorySpec("mirror", 0.7, 1.0, 1.5, True, ("white", "black", "brown"), ("glass",), "clean", "decor"),
    "vase": CategorySpec("vase", 0.25, 0.4, 0.9, False, _ALL, ("glass", "ceramic"), "bring me", "decor"),
    "rug": CategorySpec("rug", 1.8, 0.05, 0.02, False, _ALL, ("fabric",), "vacuum", "soft"),
    "refrigerator": CategorySpec("refrigerator", 0.8, 1.8, 0.9, True, ("white", "grey", "black"), ("metal",),
                                 "open", "device"),
    "oven": CategorySpec("oven", 0.7, 0.9, 0.45, True, ("black", "grey", "white"), ("metal",), "turn off", "device"),
    "bookshelf": CategorySpec("bookshelf", 1.2, 1.9, 0.95, True, ("brown", "white", "black"), _WOOD, "dust",
                              "storage"),
    "desk": CategorySpec("desk", 1.3, 0.75, 0.38, True, ("brown", "white", "black"), ("wooden", "metal", "glass"),
                         "tidy", "surface"),
    "clock": CategorySpec("clock", 0.35, 0.35, 1.9, True, ("white", "black", "brown", "red"),
                          ("wooden", "metal", "plastic"), "fix", "decor"),
    "curtain": CategorySpec("curtain", 1.5, 2.0, 1.3, True, _ALL, ("fabric",), "open", "soft"),
    "piano": CategorySpec("piano", 1.5, 1.2, 0.6, True, ("black", "brown", "white"), ("wooden",), "dust", "device"),
    "washing_machine": CategorySpec("washing machine", 0.6, 0.85, 0.43, True, ("white", "grey"), ("metal",),
                                    "empty", "device"),
    "basket": CategorySpec("basket", 0.4, 0.4, 0.2, False, ("brown", "white", "yellow"), ("wooden", "plastic"),
                           "bring me", "storage"),
    "candle": CategorySpec("candle", 0.1, 0.25, 0.9, False, ("white", "red", "yellow", "purple"), ("plastic",),
                           "light", "decor"),
    "bench": CategorySpec("bench", 1.3, 0.5, 0.25, False, ("brown", "black", "white"), ("wooden", "metal"),
                          "move", "seat"),
}  # fmt: skip
GROUPS: tuple[str, ...] = tuple(sorted({spec.group for spec in CATEGORY_SPECS.values()}))

# Which objects a room type holds: (category, weight); ``ESSENTIAL`` ones are always placed first.
ROOM_OBJECTS: dict[str, dict[str, float]] = {
    "bedroom": {"bed": 0, "chest_of_drawers": 3, "picture": 3, "lamp": 3, "cushion": 2, "clothes": 2, "mirror": 2,
                "tv_monitor": 1, "plant": 1, "chair": 1, "curtain": 2, "rug": 1, "cabinet": 1, "clock": 1},
    "bathroom": {"toilet": 0, "sink": 0, "towel": 4, "mirror": 3, "shower": 2, "bathtub": 2, "cabinet": 1,
                 "plant": 1, "basket": 1, "candle": 1},
    "toilet": {"toilet": 0, "sink": 3, "towel": 3, "mirror": 2, "picture": 1},
    "kitchen": {"counter": 0, "sink": 0, "refrigerator": 3, "oven": 3, "stool": 3, "cabinet": 3, "table": 1,
                "plant": 1, "clock": 1, "basket": 1},
    "dining_room": {"table": 0, "chair": 5, "picture": 3, "plant": 2, "vase": 2, "cabinet": 2, "lamp": 1,
                    "candle": 1, "rug": 1, "clock": 1},
    "living_room": {"sofa": 0, "table": 3, "cushion": 3, "tv_monitor": 3, "picture": 3, "plant": 2, "lamp": 2,
                    "seating": 3, "fireplace": 2, "rug": 2, "bookshelf": 1, "vase": 1, "piano": 1, "curtain": 1},
    "family_room": {"sofa": 0, "tv_monitor": 3, "seating": 3, "cushion": 2, "table": 2, "picture": 2, "lamp": 2,
                    "rug": 2, "plant": 1},
    "tv_room": {"tv_monitor": 0, "sofa": 3, "seating": 3, "cushion": 2, "lamp": 1, "rug": 1, "table": 1},
    "lounge": {"seating": 0, "sofa": 2, "table": 2, "plant": 2, "lamp": 2, "picture": 2, "fireplace": 1, "bench": 1},
    "office": {"desk": 0, "chair": 4, "bookshelf": 3, "lamp": 2, "picture": 2, "plant": 2, "cabinet": 2,
               "tv_monitor": 1, "clock": 1},
    "library": {"bookshelf": 0, "seating": 3, "table": 2, "lamp": 2, "chair": 2, "rug": 1, "plant": 1},
    "gym": {"gym_equipment": 0, "mirror": 3, "bench": 3, "towel": 2, "tv_monitor": 1, "plant": 1},
    "bar": {"counter": 0, "stool": 4, "cabinet": 2, "picture": 2, "lamp": 1, "clock": 1},
    "laundry_room": {"washing_machine": 0, "sink": 2, "basket": 3, "cabinet": 2, "clothes": 3, "towel": 2},
    "closet": {"clothes": 0, "cabinet": 2, "chest_of_drawers": 2, "mirror": 2, "basket": 1},
    "entryway": {"bench": 2, "mirror": 2, "plant": 3, "picture": 2, "cabinet": 2, "clock": 1, "rug": 2, "lamp": 1},
    "hallway": {"picture": 4, "plant": 2, "cabinet": 1, "lamp": 1, "clock": 1, "vase": 1, "bench": 1, "rug": 1},
    "stairs": {"picture": 2, "plant": 1},
}  # fmt: skip
ESSENTIAL_WEIGHT = 0

# Room-type choice for ordinary band rooms: ground floor (living/service) and upper floors (private).
GROUND_ROOMS: dict[str, float] = {
    "living_room": 0,
    "kitchen": 0,
    "dining_room": 0,
    "bathroom": 2,
    "toilet": 1.5,
    "office": 2,
    "family_room": 1.5,
    "tv_room": 1,
    "laundry_room": 1,
    "bedroom": 2,
    "library": 0.7,
    "bar": 0.5,
    "gym": 0.6,
    "lounge": 1,
    "entryway": 0.8,
    "closet": 0.5,
}
UPPER_ROOMS: dict[str, float] = {
    "bedroom": 0,
    "bathroom": 0,
    "office": 2,
    "closet": 1,
    "tv_room": 1,
    "lounge": 1,
    "gym": 0.8,
    "library": 0.6,
    "toilet": 0.8,
    "laundry_room": 0.5,
}
SMALL_ROOMS: tuple[str, ...] = ("bathroom", "toilet", "closet", "laundry_room")
OPEN_PLAN_PAIRS: frozenset[frozenset[str]] = frozenset(
    frozenset(p) for p in (("living_room", "dining_room"), ("kitchen", "dining_room"), ("living_room", "kitchen"))
)

FLOOR_NAMES: tuple[str, ...] = ("first", "second", "third", "fourth")
STRUCTURE_TOKENS: tuple[str, ...] = ("door", "stairs", "floor", "ceiling", "wall", "window")


def room_name(rtype: str) -> str:
    return ROOM_NAMES[rtype]


def object_name(category: str) -> str:
    return CATEGORY_SPECS[category].name
