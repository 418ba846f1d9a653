"""The default candidate waypoint predictor: a heat map over 120 angles x 12 distances from free-space depth, NMS.

The paper bridges discrete and continuous with Hong et al.'s *learned* predictor (RGB-D of 12 views -> heat map of
120 angles (3 deg) x 12 distances (0.25 m), NMS, up to 5 waypoints). samenav's learned one is
``waypoint_model.LearnedPredictor``; this one, the default (it scored the higher R2R-CE SR, docs/continuous.md), is
**not learned**: it reads the same quantity a depth camera gives, the distance to the first wall along
each of the 120 headings (ray casting against the house's walls), and scores each (angle, distance) cell by

    heat = free * exp(-(r - target)^2 / (2 sigma^2)) * (0.3 + 0.7 * min(depth, d_open) / d_open)

with ``free`` = the cell keeps ``clearance`` and the ray up to it ``path_clearance`` from walls (checked every 5 cm),
``target = min(depth - clearance, preferred)`` (a step of about the graph's 2.25 m, shorter toward near walls) and
the last factor favouring open directions (doors, corridors, across the room). A visible stair pad within reach is
always proposed (a learned predictor sees the steps; ray casting cannot). NMS takes the hottest cell (ties: the
direction farthest from those kept), suppresses its angular wedge (+- ``nms_window`` bins at every distance) and
repeats, keeping at most ``max_waypoints`` cells above ``min_heat``. NMS and the stair rule are shared with the
learned predictor (``waypoints_from_heat``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from samenav.sim.continuous.space import HouseSpace

__all__ = ["RayCastPredictor", "Waypoint", "WaypointConfig", "free_cells", "heatmap", "nms", "predict_waypoints",
           "waypoints_from_heat"]

FINE = 0.05  # metres between the clearance checks along a ray


@dataclass(frozen=True)
class WaypointConfig:
    num_angles: int = 120  # 3 deg bins, heading of bin a = a * 360 / num_angles (absolute, MatterSim convention)
    num_distances: int = 12  # distance of bin k = (k + 1) * distance_step
    distance_step: float = 0.25
    max_waypoints: int = 5
    nms_window: int = 10  # angular half-width of the suppressed wedge, in bins (30 deg)
    min_heat: float = 0.15
    clearance: float = 0.3  # metres a waypoint keeps from walls
    path_clearance: float = 0.15  # metres the straight way to it keeps from walls (agent radius + margin)
    preferred: float = 2.25  # metres (MP3D viewpoint spacing)
    sigma: float = 0.5
    open_depth: float = 10.0  # depth at which a direction counts as fully open
    max_depth: float = 10.0
    stair_range: float = 3.0  # stair pads within this distance are proposed


@dataclass(frozen=True)
class Waypoint:
    """A proposed waypoint: absolute heading and distance from the agent, floor-level position and floor."""

    heading: float
    distance: float
    x: float
    y: float
    floor: int
    heat: float
    stairs: bool = False


def _angles(cfg: WaypointConfig) -> np.ndarray:
    return np.arange(cfg.num_angles) * (2 * math.pi / cfg.num_angles)


def free_cells(
    space: HouseSpace, floor: int, xy: np.ndarray, cfg: WaypointConfig = WaypointConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """(num_angles, num_distances) cells an agent can reach in a straight line (the cell keeps ``clearance`` and
    the way to it ``path_clearance`` from walls) and the (num_angles,) free-space depth at ``xy``.

    What %Open of a predictor's waypoints counts, and the ray-cast heat map's mask."""
    angles = _angles(cfg)
    depth = space.depth(floor, xy, angles, cfg.max_depth)  # (A,)
    radii = (np.arange(cfg.num_distances) + 1) * cfg.distance_step  # (K,)
    dirs = np.stack([np.sin(angles), np.cos(angles)], 1)
    points = xy[None, None, :] + radii[None, :, None] * dirs[:, None, :]  # (A, K, 2)
    clear = space.clearance_fast(floor, points.reshape(-1, 2)).reshape(len(angles), len(radii))
    # the straight way out must stay clear too, checked every 5 cm (a door jamb is thin); an agent already close to
    # a wall may leave it as long as it gets no closer
    fine = np.arange(1, round(radii[-1] / FINE) + 1) * FINE  # (S,)
    samples = xy[None, None, :] + fine[None, :, None] * dirs[:, None, :]
    fine_clear = space.clearance_fast(floor, samples.reshape(-1, 2)).reshape(len(angles), len(fine))
    need = min(cfg.path_clearance, float(space.clearance_fast(floor, xy[None])[0]) - 0.02)
    way = np.logical_and.accumulate((fine_clear >= need) & (fine[None, :] <= depth[:, None] - need), 1)
    at = np.clip(np.round(radii / FINE).astype(int) - 1, 0, len(fine) - 1)
    return way[:, at] & (clear >= cfg.clearance), depth


def heatmap(space: HouseSpace, floor: int, xy: np.ndarray, cfg: WaypointConfig = WaypointConfig()) -> np.ndarray:
    """(num_angles, num_distances) waypoint heat at floor-level position ``xy`` (non-learned, see module doc)."""
    free, depth = free_cells(space, floor, xy, cfg)
    radii = (np.arange(cfg.num_distances) + 1) * cfg.distance_step  # (K,)
    target = np.minimum(depth - cfg.clearance, cfg.preferred)[:, None]
    openness = 0.3 + 0.7 * np.minimum(depth, cfg.open_depth)[:, None] / cfg.open_depth
    heat = np.exp(-((radii[None, :] - target) ** 2) / (2 * cfg.sigma**2)) * openness
    return np.where(free, heat, 0.0)


def nms(heat: np.ndarray, cfg: WaypointConfig = WaypointConfig()) -> list[tuple[int, int]]:
    """(angle bin, distance bin) of the kept peaks, hottest first."""
    heat = heat.copy()
    a_bins = heat.shape[0]
    kept: list[tuple[int, int]] = []
    bins = np.arange(a_bins)
    while len(kept) < cfg.max_waypoints:
        # ties (an open room) go to the direction farthest from the kept ones, not to the lowest angle index
        if kept:
            gap = np.min([np.abs((bins - a + a_bins // 2) % a_bins - a_bins // 2) for a, _ in kept], axis=0)
        else:
            gap = np.zeros(a_bins)
        flat = int(np.argmax(heat + 1e-6 * gap[:, None]))
        a, k = divmod(flat, heat.shape[1])
        if heat[a, k] < cfg.min_heat:
            break
        kept.append((a, k))
        wedge = (a + np.arange(-cfg.nms_window, cfg.nms_window + 1)) % a_bins
        heat[wedge, :] = 0.0
    return kept


def predict_waypoints(
    space: HouseSpace, floor: int, xy: np.ndarray, cfg: WaypointConfig = WaypointConfig()
) -> list[Waypoint]:
    """Up to ``max_waypoints`` waypoints around ``xy`` (stairs first when a pad is in reach), hottest first."""
    xy = np.asarray(xy, dtype=np.float64).reshape(2)
    return waypoints_from_heat(space, floor, xy, heatmap(space, floor, xy, cfg), cfg)


def waypoints_from_heat(
    space: HouseSpace, floor: int, xy: np.ndarray, heat: np.ndarray, cfg: WaypointConfig = WaypointConfig()
) -> list[Waypoint]:
    """NMS of any predictor's (num_angles, num_distances) heat map -> waypoints, with the visible stair pads in
    reach proposed first (the ray-cast and the learned predictor share this step)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(2)
    heat = np.array(heat, dtype=np.float64)
    step = 2 * math.pi / cfg.num_angles
    stairs: dict[tuple[int, int], Waypoint] = {}
    for flight in space.flights:
        if not flight.touches(floor) or flight.contains(*xy):
            continue
        c = np.asarray(flight.center)
        off = c - xy
        dist = float(np.hypot(*off))
        if dist > cfg.stair_range or dist < 1e-6:
            continue
        if not space.line_of_sight(floor, xy[None], c[None])[0]:
            continue
        h = math.atan2(off[0], off[1]) % (2 * math.pi)
        a = round(h / step) % cfg.num_angles
        k = min(cfg.num_distances - 1, max(0, round(dist / cfg.distance_step) - 1))
        heat[a, k] = 2.0  # above any heat-map cell: NMS keeps it first
        stairs[(a, k)] = Waypoint(h, dist, float(c[0]), float(c[1]), flight.other(floor), 2.0, stairs=True)
    out = []
    for a, k in nms(heat, cfg):
        if (a, k) in stairs:
            out.append(stairs[(a, k)])
            continue
        h = a * step
        r = (k + 1) * cfg.distance_step
        out.append(Waypoint(h, r, float(xy[0] + r * math.sin(h)), float(xy[1] + r * math.cos(h)), floor,
                            float(heat[a, k])))  # fmt: skip
    return out


class RayCastPredictor:
    """The default, non-learned predictor behind the ``WaypointPredictor`` interface the env calls."""

    name = "raycast"

    def __init__(self, cfg: WaypointConfig | None = None) -> None:
        self.cfg = cfg or WaypointConfig()

    def heat(self, space: HouseSpace, floor: int, xy: np.ndarray, views: np.ndarray | None = None) -> np.ndarray:
        return heatmap(space, floor, np.asarray(xy, dtype=np.float64).reshape(2), self.cfg)

    def predict(self, space: HouseSpace, floor: int, xy: np.ndarray, views: np.ndarray | None = None) -> list[Waypoint]:
        """Waypoints at ``xy``; ``views`` (the stored panorama the agent sees) is what a learned predictor reads."""
        return waypoints_from_heat(space, floor, xy, self.heat(space, floor, xy, views), self.cfg)
