"""Free space of one procedural house: walls per floor, stairs, and the low-level motion of a round agent.

Why this shape: the generator keeps each floor's walls as 2D segments with door gaps (``House.walls``), which is all
a continuous agent needs to collide with; heights only matter at the stairs. Coordinates are MatterSim's (z up,
metres, heading 0 facing +y and growing clockwise seen from above); a position is ``(x, y)`` plus a floor index.

Motion (VLN-CE's action space): STOP, FORWARD 0.25 m, TURN_LEFT / TURN_RIGHT 15 deg. A forward step is
split into short sub-steps; a sub-step that would bring the agent's centre closer than ``agent_radius`` to a wall (or
cross one) is replaced by its projection on that wall's direction (sliding), and the step ends where even that is
blocked. Doors are gaps in the segments, so they need no special case.

Stairs: every flight between floors f and f+1 has a round *stair pad* in the stair room (the same rectangle on both
floors). Entering the pad (outside -> inside in one step) moves the agent to the flight's other floor; standing inside
never re-triggers, so walking on after arriving is safe. With several flights the pads sit side by side (x offsets)
so that a middle floor's two flights are never ambiguous. The rule is ours (the world's flights are bare graph
edges), documented in docs/continuous.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from samenav.sim.walls import ray_hit, segments_cross

if TYPE_CHECKING:
    from samenav.world.house import House

__all__ = [
    "ACTIONS",
    "FORWARD",
    "FORWARD_STEP",
    "STOP",
    "TURN_ANGLE",
    "TURN_LEFT",
    "TURN_RIGHT",
    "AgentState",
    "Flight",
    "HouseSpace",
]

STOP, FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3  # Habitat / VLN-CE action ids
ACTIONS = ("STOP", "FORWARD", "TURN_LEFT", "TURN_RIGHT")
FORWARD_STEP = 0.25  # metres
TURN_ANGLE = math.radians(15.0)
SUB_STEP = 0.05  # collision sub-step (< 2 * agent radius, so no wall can be jumped)
PAD_RADIUS = 0.45
PAD_OFFSET = 0.6  # x offset of alternating flights' pads from the stair-room centre
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class AgentState:
    """Continuous pose: floor-level position, floor index and heading (radians, [0, 2pi))."""

    x: float
    y: float
    floor: int
    heading: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class Flight:
    """Stairs between floor ``lower`` and ``lower + 1``; the pad is a disc on both floors."""

    lower: int
    center: tuple[float, float]
    radius: float = PAD_RADIUS

    def other(self, floor: int) -> int:
        return self.lower + 1 if floor == self.lower else self.lower

    def touches(self, floor: int) -> bool:
        return floor in (self.lower, self.lower + 1)

    def contains(self, x: float, y: float) -> bool:
        return (x - self.center[0]) ** 2 + (y - self.center[1]) ** 2 < self.radius**2


def segment_distances(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(K, M) distances from points (K, 2) to wall segments (M, 4)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(walls) == 0:
        return np.full((len(points), 0), np.inf)
    a = walls[None, :, 0:2]
    ab = walls[None, :, 2:4] - a
    ap = points[:, None, :] - a
    denom = np.maximum((ab**2).sum(-1), 1e-12)
    t = np.clip((ap * ab).sum(-1) / denom, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=-1)


class HouseSpace:
    """Walls, floors and stair pads of one house, with collision-aware motion.

    Args:
        house: the generated ``House`` (``samenav.world.build.rebuild_house``).
        agent_radius: the agent's centre keeps this distance from every wall (VLN-CE: 0.1 m).
    """

    def __init__(self, house: House, agent_radius: float = 0.1) -> None:
        self.house = house
        self.scan = house.scan
        self.agent_radius = float(agent_radius)
        self.walls = [np.asarray(w, dtype=np.float64).reshape(-1, 4) for w in house.walls]
        self.floor_z = [float(z) for z in house.floor_z]
        self.num_floors = len(self.floor_z)
        self.floor_height = self.floor_z[1] - self.floor_z[0] if self.num_floors > 1 else 3.0
        self.flights = self._flights(house)
        all_walls = np.concatenate(self.walls) if any(len(w) for w in self.walls) else np.zeros((1, 4))
        pts = all_walls.reshape(-1, 2)
        self.bounds = (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max()))
        # viewpoints whose features stand in for the agent's camera (stair-flight viewpoints count on the lower floor)
        self.vp_ids = list(house.vp_ids)
        self.vp_xy = np.asarray(house.pos, dtype=np.float64)[:, :2]
        self.vp_floor = np.asarray(house.vp_floor, dtype=np.int64)
        self.camera_height = float(np.mean(house.height))
        self._raster: list[np.ndarray | None] = [None] * self.num_floors

    # -- approximate clearance (a distance-transform raster) ---------------------------------------------------------
    RASTER_CELL = 0.05

    def _clearance_raster(self, floor: int) -> np.ndarray:
        """Distance from every raster cell centre to the nearest wall, by EDT of the rasterised walls (error
        under one cell); the waypoint heat map and the geodesic grid read it instead of exact point-segment tests."""
        raster = self._raster[floor]
        if raster is None:
            cell = self.RASTER_CELL
            x0, y0, x1, y1 = self.bounds
            w, h = int(np.ceil((x1 - x0) / cell)) + 9, int(np.ceil((y1 - y0) / cell)) + 9
            wall = np.zeros((h, w), dtype=bool)
            for seg in self.walls[floor]:
                n = max(2, int(np.ceil(np.hypot(seg[2] - seg[0], seg[3] - seg[1]) / (cell / 3))) + 1)
                t = np.linspace(0.0, 1.0, n)
                ix = np.floor((seg[0] + t * (seg[2] - seg[0]) - x0) / cell).astype(int) + 4
                iy = np.floor((seg[1] + t * (seg[3] - seg[1]) - y0) / cell).astype(int) + 4
                wall[iy, ix] = True
            raster = ndimage.distance_transform_edt(~wall) * cell if wall.any() else np.full((h, w), np.inf)
            self._raster[floor] = raster
        return raster

    def clearance_fast(self, floor: int, points: np.ndarray) -> np.ndarray:
        """(K,) approximate distance to the nearest wall (within ~0.05 m; outside the house: 0)."""
        raster = self._clearance_raster(floor)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        ix = np.floor((pts[:, 0] - self.bounds[0]) / self.RASTER_CELL).astype(np.int64) + 4
        iy = np.floor((pts[:, 1] - self.bounds[1]) / self.RASTER_CELL).astype(np.int64) + 4
        inside = (ix >= 0) & (iy >= 0) & (ix < raster.shape[1]) & (iy < raster.shape[0])
        out = np.zeros(len(pts))
        out[inside] = raster[iy[inside], ix[inside]]
        return out

    # -- layout -------------------------------------------------------------------------------------------------
    @staticmethod
    def _flights(house: House) -> list[Flight]:
        stairs = {r.floor: r for r in house.rooms if r.rtype == "stairs"}
        lowers = [f for f in range(len(house.floor_z) - 1) if f in stairs and f + 1 in stairs]
        flights = []
        for f in lowers:
            cx, cy = stairs[f].center
            dx = 0.0 if len(lowers) == 1 else (-PAD_OFFSET if f % 2 == 0 else PAD_OFFSET)
            flights.append(Flight(f, (cx + dx, cy)))
        return flights

    def floor_of_z(self, z: float) -> int:
        """Floor of a floor-level height: the highest floor at most 0.25 m above ``z`` (mid-flight -> lower)."""
        floor = 0
        for f, fz in enumerate(self.floor_z):
            if fz <= z + 0.25:
                floor = f
        return floor

    def position(self, state: AgentState, camera: bool = True) -> np.ndarray:
        """(3,) MatterSim position: floor level, or the camera (as viewpoint positions are) with ``camera``."""
        z = self.floor_z[state.floor] + (self.camera_height if camera else 0.0)
        return np.array([state.x, state.y, z])

    # -- queries ------------------------------------------------------------------------------------------------
    def clearance(self, floor: int, points: np.ndarray) -> np.ndarray:
        """(K,) distance from each point to the nearest wall of ``floor``."""
        d = segment_distances(points, self.walls[floor])
        return d.min(axis=1) if d.shape[1] else np.full(d.shape[0], np.inf)

    def line_of_sight(self, floor: int, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(K,) True where segment p[k] -> q[k] crosses no wall of ``floor``."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        return ~segments_cross(p, q, self.walls[floor]).any(axis=1)

    def depth(self, floor: int, origin: np.ndarray, headings: np.ndarray, max_dist: float) -> np.ndarray:
        """Free-space depth along each heading: distance to the first wall, capped at ``max_dist``."""
        walls = self.walls[floor]
        if len(walls) == 0:
            return np.full(len(headings), float(max_dist))
        return ray_hit(np.asarray(origin, dtype=np.float64), np.asarray(headings, dtype=np.float64), walls, max_dist)

    def is_free(self, floor: int, x: float, y: float) -> bool:
        return bool(self.clearance(floor, np.array([[x, y]]))[0] >= self.agent_radius - 1e-9)

    def nearest_viewpoint(self, floor: int, xy: np.ndarray) -> int:
        """Index of the nearest viewpoint of ``floor`` in line of sight (else the nearest of the floor, else any)."""
        idx = np.flatnonzero(self.vp_floor == floor)
        if len(idx) == 0:
            idx = np.arange(len(self.vp_ids))
        d = np.linalg.norm(self.vp_xy[idx] - xy[None, :], axis=1)
        order = idx[np.argsort(d, kind="stable")]
        near = order[:12]
        los = self.line_of_sight(floor, np.repeat(xy[None, :], len(near), 0), self.vp_xy[near])
        return int(near[np.argmax(los)]) if los.any() else int(order[0])

    # -- motion -------------------------------------------------------------------------------------------------
    def step(self, state: AgentState, action: int) -> tuple[AgentState, bool]:
        """Apply one low-level action; returns the new state and whether a forward step was obstructed."""
        if action == STOP:
            return state, False
        if action == TURN_LEFT:
            return replace(state, heading=(state.heading - TURN_ANGLE) % TWO_PI), False
        if action == TURN_RIGHT:
            return replace(state, heading=(state.heading + TURN_ANGLE) % TWO_PI), False
        if action != FORWARD:
            valid = ", ".join(f"{i}={n}" for i, n in enumerate(ACTIONS))
            raise ValueError(f"unknown action {action!r}; valid: {valid}")
        d = FORWARD_STEP * np.array([math.sin(state.heading), math.cos(state.heading)])
        xy, collided = self.slide(state.floor, state.xy, d)
        floor = self._stairs(state.floor, state.xy, xy)
        return AgentState(float(xy[0]), float(xy[1]), floor, state.heading), collided

    def slide(self, floor: int, start: np.ndarray, displacement: np.ndarray) -> tuple[np.ndarray, bool]:
        """Move ``start`` by ``displacement`` as far as the walls allow, sliding along them; (end, obstructed)."""
        walls = self.walls[floor]
        length = float(np.linalg.norm(displacement))
        if length == 0.0 or len(walls) == 0:
            return start + displacement, False
        # only walls the move could touch
        near = self.clearance_walls(floor, start, length + self.agent_radius + SUB_STEP)
        if self._clear_segment(near, start, start + displacement):  # the common case: nothing within reach
            return start + displacement, False
        n = max(1, math.ceil(length / SUB_STEP))
        step = displacement / n
        pos = np.array(start, dtype=np.float64)
        collided = False
        for _ in range(n):
            nxt = pos + step
            if self._free_move(near, pos, nxt):
                pos = nxt
                continue
            collided = True
            d = segment_distances(nxt[None], near)[0]
            w = near[int(np.argmin(d))]
            tangent = w[2:4] - w[0:2]
            tangent = tangent / max(float(np.linalg.norm(tangent)), 1e-12)
            slid = float(step @ tangent) * tangent
            if float(np.linalg.norm(slid)) < 1e-6 or not self._free_move(near, pos, pos + slid):
                break
            pos = pos + slid
            step = slid  # keep sliding along the wall for the rest of the step
        return pos, collided

    def clearance_walls(self, floor: int, center: np.ndarray, radius: float) -> np.ndarray:
        walls = self.walls[floor]
        d = segment_distances(center[None], walls)[0]
        return walls[d <= radius]

    def _clear_segment(self, walls: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the whole move a -> b keeps the agent radius from every wall (segment-segment distance)."""
        if len(walls) == 0:
            return True
        if segments_cross(a[None], b[None], walls).any():
            return False
        ends = segment_distances(np.stack([a, b]), walls).min()
        corners = segment_distances(walls.reshape(-1, 2), np.concatenate([a, b])[None]).min()
        return bool(min(ends, corners) >= self.agent_radius)

    def _free_move(self, walls: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
        if len(walls) == 0:
            return True
        if segments_cross(a[None], b[None], walls).any():
            return False
        cb = float(segment_distances(b[None], walls).min())
        if cb >= self.agent_radius:
            return True
        # already too close (e.g. a start pose near a wall): allow moves that do not get closer
        return cb > float(segment_distances(a[None], walls).min()) + 1e-9

    def _stairs(self, floor: int, before: np.ndarray, after: np.ndarray) -> int:
        for flight in self.flights:
            if flight.touches(floor) and flight.contains(*after) and not flight.contains(*before):
                return flight.other(floor)
        return floor

    def flight_at(self, floor: int, x: float, y: float) -> Flight | None:
        for flight in self.flights:
            if flight.touches(floor) and flight.contains(x, y):
                return flight
        return None
