"""House layout: floors of typed rectangular rooms around a hallway, doors, stairs, and the viewpoint graph.

Why this shape: MP3D homes are mostly rooms opening onto corridors, with a few room-to-room doors and open-plan
living areas, stairs between floors and panoramas ~2.25 m apart. A hallway spine with rooms on both sides gives
that branching (3-5 choices at the hallway) with a handful of parameters. Doors are placed *through* a pair of
viewpoints so every door carries at least one edge with a true line of sight, which keeps each floor connected
by construction; walls (with door gaps) are kept per floor for occlusion by the camera and ``visible`` lists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from samenav.sim.walls import line_of_sight
from samenav.world import catalog
from samenav.world.config import HouseConfig

MIN_ROOM = 2.6  # metres: smallest room side
WALL_MARGIN = 0.4  # viewpoints stay this far from walls
DOOR_WIDTH = 0.9
VISIBLE_RANGE = 14.0


@dataclass
class Room:
    rid: int
    floor: int
    rtype: str
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def name(self) -> str:
        return catalog.room_name(self.rtype)

    def contains(self, x: float, y: float, eps: float = 1e-6) -> bool:
        return self.x0 - eps <= x <= self.x1 + eps and self.y0 - eps <= y <= self.y1 + eps


@dataclass
class Door:
    """An opening in the wall shared by rooms ``a`` and ``b`` (``kind``: door | opening)."""

    a: int
    b: int
    floor: int
    p0: tuple[float, float]
    p1: tuple[float, float]
    kind: str = "door"

    @property
    def center(self) -> tuple[float, float]:
        return ((self.p0[0] + self.p1[0]) / 2, (self.p0[1] + self.p1[1]) / 2)


@dataclass
class ObjectInstance:
    """A placed object; ``oid`` is unique within the house (REVERIE ``objId``)."""

    oid: int
    category: str
    colour: str
    material: str
    size: str | None  # "small" | "large" | None (ordinary)
    room: int
    floor: int
    position: np.ndarray  # (3,) centre, metres
    width: float
    height: float

    @property
    def name(self) -> str:
        return catalog.object_name(self.category)

    def phrase(self, colour: bool = True, material: bool = False, size: bool = False) -> str:
        words = []
        if size and self.size:
            words.append(self.size)
        if colour:
            words.append(self.colour)
        if material:
            words.append(self.material)
        words.append(self.name)
        return " ".join(words)


@dataclass
class House:
    """One scan: geometry, viewpoints and the navigation graph (+ objects, added by ``objects.place_objects``)."""

    scan: str
    index: int
    split: str
    num_floors: int
    floor_z: list[float]
    rooms: list[Room]
    doors: list[Door]
    walls: list[np.ndarray]  # per floor (M, 4) wall segments x0, y0, x1, y1
    vp_ids: list[str]
    pos: np.ndarray  # (N, 3) camera positions
    height: np.ndarray  # (N,) camera height above the floor
    vp_room: np.ndarray  # (N,) room id
    vp_floor: np.ndarray  # (N,) floor index (stair viewpoints: the lower floor)
    yaw: np.ndarray  # (N,) panorama yaw (pose rotation only)
    adj: np.ndarray  # (N, N) bool navigable edges
    visible: np.ndarray  # (N, N) bool
    objects: list[ObjectInstance] = field(default_factory=list)

    @property
    def num_viewpoints(self) -> int:
        return len(self.vp_ids)

    def room_of(self, vp: int) -> Room:
        return self.rooms[int(self.vp_room[vp])]

    def room_at(self, floor: int, x: float, y: float) -> Room | None:
        for room in self.rooms:
            if room.floor == floor and room.contains(x, y):
                return room
        return None

    def pose(self, vp: int) -> list[float]:
        """MatterSim 4x4 row-major camera pose: yaw about z, translation = camera position."""
        c, s = math.cos(self.yaw[vp]), math.sin(self.yaw[vp])
        x, y, z = (float(v) for v in self.pos[vp])
        return [c, -s, 0.0, x, s, c, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0]


# ----------------------------------------------------------------------------------------------------------- ids

_ALNUM = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"


def scan_id(rng: np.random.Generator) -> str:
    """An 11-character MP3D-like scan id (e.g. ``17DRP5sb8fy``)."""
    return "".join(_ALNUM[i] for i in rng.integers(0, len(_ALNUM), size=11))


def viewpoint_id(rng: np.random.Generator) -> str:
    """A 32-hex-digit MP3D-like panorama id."""
    return rng.bytes(16).hex()


# ------------------------------------------------------------------------------------------------ floor plans


def _split_length(rng: np.random.Generator, length: float, lo: float, hi: float) -> list[float]:
    """Split ``length`` into widths within [lo, hi] (as far as possible), randomly."""
    kmin = max(1, math.ceil(length / hi))
    kmax = max(kmin, math.floor(length / lo))
    k = int(rng.integers(kmin, kmax + 1))
    w = rng.uniform(0.75, 1.25, size=k)
    w = w / w.sum() * length
    return [float(v) for v in w]


@dataclass
class _Plan:
    """Shared frame of all floors: outline, hallway band and the stairs slot."""

    width: float
    depth: float
    hall_y0: float
    hall_y1: float
    left_end: float  # hallway x-range [left_end, right_end]; end rooms outside it
    right_end: float
    stairs: tuple[float, float, float, float] | None  # x0, y0, x1, y1 (lower band, next to the hallway)


def _make_plan(rng: np.random.Generator, cfg: HouseConfig, floors: int) -> _Plan:
    width = float(rng.uniform(*cfg.width))
    depth = float(rng.uniform(*cfg.depth))
    hall = cfg.hallway_width
    lower = float(rng.uniform(MIN_ROOM + 0.4, max(MIN_ROOM + 0.4, depth - hall - MIN_ROOM - 0.4)))
    hall_y0, hall_y1 = lower, lower + hall
    left_end = float(rng.uniform(3.0, 4.5)) if rng.random() < 0.5 else 0.0
    right_end = width - (float(rng.uniform(3.0, 4.5)) if rng.random() < 0.5 else 0.0)
    stairs = None
    if floors > 1:
        sw = 2.4
        if rng.random() < 0.5:
            stairs = (right_end - sw, 0.0, right_end, hall_y0)
        else:
            stairs = (left_end, 0.0, left_end + sw, hall_y0)
    return _Plan(width, depth, hall_y0, hall_y1, left_end, right_end, stairs)


def _floor_rects(rng: np.random.Generator, cfg: HouseConfig, plan: _Plan) -> tuple[list[tuple], list[tuple]]:
    """Room rectangles of one floor as (x0, y0, x1, y1, role) and required door pairs (index pairs)."""
    rects: list[tuple] = [(plan.left_end, plan.hall_y0, plan.right_end, plan.hall_y1, "hallway")]
    doors: list[tuple[int, int]] = []
    lo, hi = cfg.room_width
    if plan.left_end > 0:
        rects.append((0.0, 0.0, plan.left_end, plan.depth, "room"))
        doors.append((0, len(rects) - 1))
    if plan.right_end < plan.width:
        rects.append((plan.right_end, 0.0, plan.width, plan.depth, "room"))
        doors.append((0, len(rects) - 1))
    bands = [(0.0, plan.hall_y0, "lower"), (plan.hall_y1, plan.depth, "upper")]
    for y0, y1, band in bands:
        x0, x1 = plan.left_end, plan.right_end
        if band == "lower" and plan.stairs is not None:
            sx0, sy0, sx1, sy1 = plan.stairs
            rects.append((sx0, sy0, sx1, sy1, "stairs"))
            doors.append((0, len(rects) - 1))
            if sx0 <= x0 + 1e-6:
                x0 = sx1
            else:
                x1 = sx0
        if x1 - x0 < MIN_ROOM:
            continue
        x = x0
        for w in _split_length(rng, x1 - x0, lo, hi):
            deep = y1 - y0
            if deep > 2 * MIN_ROOM + 0.6 and rng.random() < 0.5:  # inner room on the hallway, outer behind it
                cut = float(rng.uniform(MIN_ROOM, deep - MIN_ROOM))
                if band == "lower":
                    inner, outer = (x, y1 - cut, x + w, y1), (x, y0, x + w, y1 - cut)
                else:
                    inner, outer = (x, y0, x + w, y0 + cut), (x, y0 + cut, x + w, y1)
                rects.append((*inner, "room"))
                doors.append((0, len(rects) - 1))
                rects.append((*outer, "room"))
                doors.append((len(rects) - 2, len(rects) - 1))
            else:
                rects.append((x, y0, x + w, y1, "room"))
                doors.append((0, len(rects) - 1))
            x += w
    return rects, doors


def _assign_types(rng: np.random.Generator, rects: list[tuple], floor: int) -> list[str]:
    """Room types: essentials of the floor to the largest rooms, the rest by weighted priors (small = service)."""
    types = ["hallway" if r[4] == "hallway" else "stairs" if r[4] == "stairs" else "" for r in rects]
    free = [i for i, r in enumerate(rects) if r[4] == "room"]
    free.sort(key=lambda i: -(rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1]))
    priors = catalog.GROUND_ROOMS if floor == 0 else catalog.UPPER_ROOMS
    essentials = [t for t, w in priors.items() if w == 0]
    for t, i in zip(essentials, list(free)):
        types[i] = t
        free.remove(i)
    optional = [t for t, w in priors.items() if w > 0]
    weights = np.array([priors[t] for t in optional], dtype=float)
    for i in free:
        area = (rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1])
        if area < 9.0:
            choices = [t for t in catalog.SMALL_ROOMS]
            types[i] = choices[int(rng.integers(len(choices)))]
        else:
            types[i] = optional[int(rng.choice(len(optional), p=weights / weights.sum()))]
    return types


def _shared_wall(a: Room, b: Room) -> tuple[str, float, float, float] | None:
    """(axis, coordinate, lo, hi) of the wall segment shared by two rooms, or None."""
    eps = 1e-6
    for xa, xb in ((a.x1, b.x0), (a.x0, b.x1)):
        if abs(xa - xb) < eps:
            lo, hi = max(a.y0, b.y0), min(a.y1, b.y1)
            if hi - lo > 1.2:
                return ("x", xa, lo, hi)
    for ya, yb in ((a.y1, b.y0), (a.y0, b.y1)):
        if abs(ya - yb) < eps:
            lo, hi = max(a.x0, b.x0), min(a.x1, b.x1)
            if hi - lo > 1.2:
                return ("y", ya, lo, hi)
    return None


def _room_viewpoints(rng: np.random.Generator, room: Room, cfg: HouseConfig) -> list[tuple[float, float, int, int]]:
    """Jittered grid cells inside a room: (x, y, i, j)."""
    w, h = room.x1 - room.x0, room.y1 - room.y0
    nx = max(1, round(w / cfg.spacing))
    ny = max(1, round(h / cfg.spacing))
    out = []
    for j in range(ny):
        for i in range(nx):
            x = room.x0 + (i + 0.5) * w / nx + rng.uniform(-cfg.jitter, cfg.jitter)
            y = room.y0 + (j + 0.5) * h / ny + rng.uniform(-cfg.jitter, cfg.jitter)
            x = min(max(x, room.x0 + WALL_MARGIN), room.x1 - WALL_MARGIN)
            y = min(max(y, room.y0 + WALL_MARGIN), room.y1 - WALL_MARGIN)
            out.append((x, y, i, j))
    return out


def _door_pair(
    pos2: np.ndarray, va: list[int], vb: list[int], axis: str, c: float, lo: float, hi: float, margin: float
) -> tuple[float, int, int, float] | None:
    """Closest viewpoint pair (one per room) whose segment crosses the shared wall inside [lo, hi] +- margin."""
    k = 0 if axis == "x" else 1
    best = None
    for i in va:
        for j in vb:
            p, q = pos2[i], pos2[j]
            if abs(q[k] - p[k]) < 1e-9:
                continue
            t = (c - p[k]) / (q[k] - p[k])
            cross = float(p[1 - k] + t * (q[1 - k] - p[1 - k]))
            if not (lo + margin <= cross <= hi - margin):
                continue
            d = float(np.hypot(*(q - p)))
            if best is None or d < best[0]:
                best = (d, i, j, cross)
    return best


def _cut(walls: list[tuple[float, float, float, float]], door: Door) -> list[tuple[float, float, float, float]]:
    """Remove the door opening from every collinear, overlapping wall segment."""
    (dx0, dy0), (dx1, dy1) = door.p0, door.p1
    vertical = abs(dx0 - dx1) < 1e-9
    out = []
    for x0, y0, x1, y1 in walls:
        if vertical and abs(x0 - x1) < 1e-9 and abs(x0 - dx0) < 1e-6:
            lo, hi = sorted((y0, y1))
            a, b = sorted((dy0, dy1))
            pieces = [(lo, min(hi, a)), (max(lo, b), hi)]
            out.extend((x0, p, x0, q) for p, q in pieces if q - p > 1e-6)
        elif not vertical and abs(y0 - y1) < 1e-9 and abs(y0 - dy0) < 1e-6:
            lo, hi = sorted((x0, x1))
            a, b = sorted((dx0, dx1))
            pieces = [(lo, min(hi, a)), (max(lo, b), hi)]
            out.extend((p, y0, q, y0) for p, q in pieces if q - p > 1e-6)
        else:
            out.append((x0, y0, x1, y1))
    return out


def build_house(rng: np.random.Generator, cfg: HouseConfig, *, index: int, split: str, floors: int) -> House:
    """Generate one house with ``floors`` floors; deterministic given ``rng``."""
    scan = scan_id(rng)
    plan = _make_plan(rng, cfg, floors)
    rooms: list[Room] = []
    door_pairs: list[tuple[int, int, str]] = []
    for f in range(floors):
        rects, pairs = _floor_rects(rng, cfg, plan)
        types = _assign_types(rng, rects, f)
        base = len(rooms)
        for r, t in zip(rects, types):
            rooms.append(Room(len(rooms), f, t, r[0], r[1], r[2], r[3]))
        door_pairs.extend((base + a, base + b, "door") for a, b in pairs)
        # extra doors and open-plan openings between neighbouring non-hallway rooms
        seen = {(base + a, base + b) for a, b in pairs} | {(base + b, base + a) for a, b in pairs}
        for i in range(base + 1, len(rooms)):
            for j in range(i + 1, len(rooms)):
                if (i, j) in seen or "stairs" in (rooms[i].rtype, rooms[j].rtype):
                    continue
                if _shared_wall(rooms[i], rooms[j]) is None:
                    continue
                if frozenset((rooms[i].rtype, rooms[j].rtype)) in catalog.OPEN_PLAN_PAIRS:
                    door_pairs.append((i, j, "opening"))
                elif rng.random() < cfg.extra_door_prob:
                    door_pairs.append((i, j, "door"))

    # viewpoints
    xs: list[tuple[float, float, float]] = []
    heights: list[float] = []
    vp_room: list[int] = []
    grid: dict[int, dict[tuple[int, int], int]] = {}
    floor_z = [f * cfg.floor_height for f in range(floors)]
    for room in rooms:
        grid[room.rid] = {}
        for x, y, i, j in _room_viewpoints(rng, room, cfg):
            h = float(rng.uniform(*cfg.camera_height))
            grid[room.rid][(i, j)] = len(xs)
            xs.append((x, y, floor_z[room.floor] + h))
            heights.append(h)
            vp_room.append(room.rid)
    edges: set[tuple[int, int]] = set()
    for cells in grid.values():
        for (i, j), a in cells.items():
            steps = (((1, 0), 1.0), ((0, 1), 1.0), ((1, 1), cfg.diagonal_prob), ((1, -1), cfg.diagonal_prob))
            for (di, dj), prob in steps:
                b = cells.get((i + di, j + dj))
                if b is not None and (prob >= 1.0 or rng.random() < prob):
                    edges.add((min(a, b), max(a, b)))

    # doors through the closest viewpoint pair whose segment crosses the shared wall
    pos2 = np.array([(x, y) for x, y, _ in xs])
    doors: list[Door] = []
    door_edges: list[tuple[int, int, int]] = []  # (a, b, door index)
    for ra, rb, kind in door_pairs:
        a_room, b_room = rooms[ra], rooms[rb]
        wall = _shared_wall(a_room, b_room)
        if wall is None:
            continue
        axis, c, lo, hi = wall
        best = _door_pair(pos2, list(grid[ra].values()), list(grid[rb].values()), axis, c, lo, hi, 0.5)
        if best is None:
            best = _door_pair(pos2, list(grid[ra].values()), list(grid[rb].values()), axis, c, lo, hi, 0.2)
        if best is None:
            continue
        _, i, j, cross = best
        half = DOOR_WIDTH / 2 if kind == "door" else max(DOOR_WIDTH / 2, (hi - lo) / 2 - 0.3)
        mid = cross if kind == "door" else (lo + hi) / 2
        s0, s1 = max(lo + 0.15, mid - half), min(hi - 0.15, mid + half)
        if kind == "door":
            s0, s1 = max(lo + 0.15, min(s0, cross - 0.3)), min(hi - 0.15, max(s1, cross + 0.3))
        p0, p1 = ((c, s0), (c, s1)) if axis == "x" else ((s0, c), (s1, c))
        doors.append(Door(ra, rb, a_room.floor, p0, p1, kind))
        door_edges.append((i, j, len(doors) - 1))

    # walls with door gaps, per floor
    walls: list[np.ndarray] = []
    for f in range(floors):
        segs: list[tuple[float, float, float, float]] = []
        for r in rooms:
            if r.floor == f:
                segs += [(r.x0, r.y0, r.x1, r.y0), (r.x1, r.y0, r.x1, r.y1), (r.x1, r.y1, r.x0, r.y1),
                         (r.x0, r.y1, r.x0, r.y0)]  # fmt: skip
        for d in doors:
            if d.floor == f:
                segs = _cut(segs, d)
        walls.append(np.array(segs, dtype=float).reshape(-1, 4))

    for i, j, _ in door_edges:
        edges.add((min(i, j), max(i, j)))
    # wide openings: also connect close pairs that see each other across the opening
    for d in doors:
        if d.kind != "opening":
            continue
        for i in grid[d.a].values():
            for j in grid[d.b].values():
                if np.hypot(*(pos2[i] - pos2[j])) <= 1.45 * cfg.spacing and bool(
                    line_of_sight(pos2[i : i + 1], pos2[j : j + 1], walls[d.floor])[0]
                ):
                    edges.add((min(i, j), max(i, j)))

    # stairs: a viewpoint halfway up each flight, from the hallway end below to the far end above
    vp_floor = [rooms[r].floor for r in vp_room]
    stair_rooms = [[r for r in rooms if r.rtype == "stairs" and r.floor == f] for f in range(floors)]
    for f in range(floors - 1):
        if not stair_rooms[f] or not stair_rooms[f + 1]:
            continue
        low, up = stair_rooms[f][0], stair_rooms[f + 1][0]
        low_vps = list(grid[low.rid].values())
        up_vps = list(grid[up.rid].values())
        hall_y = plan.hall_y0
        bottom = max(low_vps, key=lambda v: xs[v][1] if hall_y >= low.y1 - 1e-6 else -xs[v][1])
        top = min(up_vps, key=lambda v: xs[v][1] if hall_y >= up.y1 - 1e-6 else -xs[v][1])
        cx, cy = low.center
        h = float(rng.uniform(*cfg.camera_height))
        mid = len(xs)
        xs.append((cx + float(rng.uniform(-0.2, 0.2)), cy, floor_z[f] + cfg.floor_height / 2 + h))
        heights.append(h)
        vp_room.append(low.rid)
        vp_floor.append(f)
        edges.add((bottom, mid))
        edges.add((top, mid))

    n = len(xs)
    pos = np.array(xs, dtype=float)
    adj = np.zeros((n, n), dtype=bool)
    for a, b in edges:
        adj[a, b] = adj[b, a] = True
    floor_arr = np.array(vp_floor)
    room_arr = np.array(vp_room)
    visible = np.zeros((n, n), dtype=bool)
    is_stair_mid = np.zeros(n, dtype=bool)
    is_stair_mid[len(pos2) :] = True  # the flight viewpoints were appended after the room grids
    for f in range(floors):
        idx = np.flatnonzero((floor_arr == f) & ~is_stair_mid)
        if len(idx) == 0:
            continue
        ii, jj = np.meshgrid(idx, idx, indexing="ij")
        p, q = pos[ii.ravel(), :2], pos[jj.ravel(), :2]
        near = np.hypot(*(p - q).T) <= VISIBLE_RANGE
        los = np.zeros(len(p), dtype=bool)
        los[near] = line_of_sight(p[near], q[near], walls[f])
        visible[ii.ravel(), jj.ravel()] = los
    for m in np.flatnonzero(is_stair_mid):
        stair_room_ids = {int(room_arr[m])} | {int(room_arr[k]) for k in np.flatnonzero(adj[m])}
        for k in range(n):
            if int(room_arr[k]) in stair_room_ids:
                visible[m, k] = visible[k, m] = True
    visible |= adj
    np.fill_diagonal(visible, True)

    vp_ids = [viewpoint_id(rng) for _ in range(n)]
    yaw = rng.uniform(0, 2 * math.pi, size=n)
    house = House(scan, index, split, floors, floor_z, rooms, doors, walls, vp_ids, pos, np.array(heights),
                  room_arr, floor_arr, yaw, adj, visible)  # fmt: skip
    _check_connected(house)
    return house


def _check_connected(house: House) -> None:
    """Every viewpoint reachable from the first (the layout guarantees it; fail loudly if a change breaks it)."""
    seen = np.zeros(house.num_viewpoints, dtype=bool)
    stack = [0]
    seen[0] = True
    while stack:
        v = stack.pop()
        for u in np.flatnonzero(house.adj[v] & ~seen):
            seen[u] = True
            stack.append(int(u))
    if not seen.all():
        missing = [house.room_of(int(v)).rtype for v in np.flatnonzero(~seen)]
        raise RuntimeError(f"house {house.scan}: {len(missing)} viewpoints unreachable (rooms {sorted(set(missing))})")
