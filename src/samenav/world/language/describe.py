"""What a path does and passes, in geometric terms every instruction generator turns into words.

A path is cut into *legs*: a leg starts with a turn (relative to the start heading or the previous edge) and
then goes (about) straight, ending where the path turns by more than ``BEND_DEG`` or changes room or floor
(people say "walk down the hallway" for a path that bends a little, so small bends do not start a new leg).
Each leg carries the rooms it leaves and enters, stairs, and a salient landmark seen near its end, so text and
views refer to the same things and "turn left" always is a real left turn of the edge headings (negative heading
change, MatterSim clockwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from samenav.world.camera import Camera, SeenObject
from samenav.world.geometry import heading1, side_word, turn_word, wrap1
from samenav.world.graph import HouseGraph
from samenav.world.house import House, Room

BEND_DEG = 45.0  # heading changes below this continue the current leg
LANDMARK_RANGE = 2.8  # metres: objects worth naming near a viewpoint
MAX_RANGE = 4.0  # the farthest any generator asks ``salient`` for
IN_PANORAMA = math.radians(60)  # the 36 views span elevations -60..60 deg: nothing steeper can be named
FLAT = frozenset({"rug"})


@dataclass
class Leg:
    vps: list[int]  # viewpoints of the leg, including its first (the turning point) and last
    turn: str  # turn kind at the start: straight | slight_left | left | slight_right | right | around
    start_room: Room
    end_room: Room
    stairs: str | None  # "up" | "down" | None
    landmark: SeenObject | None  # a salient object near the leg's end
    landmark_side: str  # ahead | left | right | behind, relative to the leg's direction
    through_door: bool


class Describer:
    """Geometry-to-language facts of one house."""

    def __init__(self, house: House, graph: HouseGraph, camera: Camera) -> None:
        self.house = house
        self.graph = graph
        self.camera = camera
        self._xy = house.pos[:, :2].tolist()
        self._near: dict[int, list[tuple[float, SeenObject]]] = {}

    def edge_heading(self, a: int, b: int) -> float:
        pa, pb = self._xy[a], self._xy[b]
        return heading1(pb[0] - pa[0], pb[1] - pa[1])

    def turn_at(self, path: list[int], i: int, heading: float) -> float:
        """Heading change before edge i (i = 0: relative to the start heading); negative = left."""
        prev = heading if i == 0 else self.edge_heading(path[i - 1], path[i])
        return wrap1(self.edge_heading(path[i], path[i + 1]) - prev)

    def salient(self, v: int, heading: float | None = None, exclude: frozenset[int] = frozenset(),
                max_dist: float = LANDMARK_RANGE) -> list[SeenObject]:  # fmt: skip
        """Nameable objects near ``v`` in its own room, most salient first (big, close, ahead of ``heading``)."""
        if max_dist > MAX_RANGE:
            raise ValueError(f"salient: max_dist {max_dist} beyond the cached range {MAX_RANGE}")
        cands = self._near.get(v)
        if cands is None:  # objects of v's own room, nameable, within the largest range asked for, with base scores
            room = int(self.house.vp_room[v])
            seen = self.camera.seen_objects(v)
            cands = [(math.sqrt(s.obj.width * s.obj.height) / max(s.distance, 0.5), s) for s in seen
                     if s.distance <= MAX_RANGE and s.obj.category not in FLAT and s.obj.room == room
                     and abs(s.elevation) < IN_PANORAMA]  # fmt: skip
            self._near[v] = cands
        out = []
        ahead = math.radians(60)
        for score, s in cands:
            if s.distance > max_dist or s.obj.oid in exclude:
                continue
            if heading is not None and abs(wrap1(s.heading - heading)) < ahead:
                score *= 1.5
            out.append((score, s.obj.oid, s))
        out.sort(key=lambda t: (-t[0], t[1]))
        return [s for _, _, s in out]

    def side_of(self, s: SeenObject, heading: float) -> str:
        return side_word(wrap1(s.heading - heading))

    def legs(self, path: list[int], heading: float, rng: np.random.Generator) -> list[Leg]:
        house = self.house
        legs: list[Leg] = []
        i = 0
        n_edges = len(path) - 1
        while i < n_edges:
            turn = turn_word(self.turn_at(path, i, heading))
            start = path[i]
            j = i
            stairs = None
            # extend while straight and in the same room / floor
            while True:
                a, b = path[j], path[j + 1]
                dz = house.pos[b, 2] - house.pos[a, 2]
                if abs(dz) > 0.5:
                    stairs = "up" if dz > 0 else "down"
                changes_room = house.vp_room[a] != house.vp_room[b]
                j += 1
                if j >= n_edges or changes_room or stairs:
                    break
                if abs(math.degrees(self.turn_at(path, j, heading))) >= BEND_DEG:
                    break
                if house.vp_room[path[j]] != house.vp_room[path[j + 1]]:
                    break
            if stairs:  # a flight is two edges: swallow the second one into the same leg
                while j < n_edges and abs(house.pos[path[j + 1], 2] - house.pos[path[j], 2]) > 0.5:
                    j += 1
            end = path[j]
            direction = self.edge_heading(path[j - 1], end)
            cands = self.salient(end, direction)
            pick = cands[int(rng.integers(min(2, len(cands))))] if cands else None
            legs.append(Leg(path[i : j + 1], turn, house.room_of(start), house.room_of(end), stairs, pick,
                            self.side_of(pick, direction) if pick else "ahead",
                            house.vp_room[start] != house.vp_room[end]))  # fmt: skip
            i = j
        return legs

    def floor_of(self, v: int) -> int:
        return int(self.house.vp_floor[v])

    def neighbour_rooms(self, room: Room) -> list[Room]:
        """Rooms sharing a door or opening with ``room``, in a stable order."""
        out = []
        for d in self.house.doors:
            other = d.b if d.a == room.rid else d.a if d.b == room.rid else None
            if other is not None and self.house.rooms[other] not in out:
                out.append(self.house.rooms[other])
        return out
