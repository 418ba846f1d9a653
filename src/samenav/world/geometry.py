"""Plane geometry for the generator: MatterSim headings, wall occlusion, turns.

Conventions (MatterSim): z up, heading 0 faces +y and grows clockwise seen from above (90 deg faces +x),
elevation positive looking up. Walls are 2D segments per floor; a line of sight is blocked when it properly
crosses one. Kept here (not in ``samenav.sim``) so the world has no dependency on the consumer side.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
NUM_VIEWS = 36
VIEW_HEADINGS = np.array([(ix % 12) * math.radians(30) for ix in range(NUM_VIEWS)])
VIEW_ELEVATIONS = np.array([(ix // 12 - 1) * math.radians(30) for ix in range(NUM_VIEWS)])
IMAGE_W, IMAGE_H, VFOV = 640, 480, math.radians(60)
FOCAL = (IMAGE_H / 2) / math.tan(VFOV / 2)  # pixels
HFOV = 2 * math.atan((IMAGE_W / 2) / FOCAL)


def heading_of(dx: float | np.ndarray, dy: float | np.ndarray) -> float | np.ndarray:
    """Absolute heading of an offset, in [0, 2pi)."""
    return np.mod(np.arctan2(dx, dy), TWO_PI)


def elevation_of(dz: float | np.ndarray, horizontal: float | np.ndarray) -> float | np.ndarray:
    return np.arctan2(dz, horizontal)


def wrap(angle: float | np.ndarray) -> float | np.ndarray:
    """Angle difference mapped to (-pi, pi]: negative = to the left, positive = to the right."""
    return np.pi - np.mod(np.pi - angle, TWO_PI)


def wrap1(angle: float) -> float:
    """Scalar ``wrap`` (pure Python: the text generators call it hundreds of thousands of times)."""
    return math.pi - (math.pi - angle) % TWO_PI


def heading1(dx: float, dy: float) -> float:
    """Scalar ``heading_of``."""
    return math.atan2(dx, dy) % TWO_PI


def point_id(heading: float, elevation: float) -> int:
    """The discretized view (0..35) nearest to a direction, ties to the lower index."""
    dh = np.abs(wrap(VIEW_HEADINGS - heading))
    de = np.abs(VIEW_ELEVATIONS - elevation)
    return int(np.argmin(np.round(np.hypot(dh, de), 9)))


def segments_cross(p: np.ndarray, q: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """For segments p[i]->q[i] (K, 2) and walls (M, 4), a (K, M) bool matrix of proper crossings."""
    if len(walls) == 0:
        return np.zeros((len(p), 0), dtype=bool)
    a = walls[None, :, 0:2]
    b = walls[None, :, 2:4]
    p = p[:, None, :]
    q = q[:, None, :]

    def orient(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])

    eps = 1e-9
    d1 = orient(a, b, p)
    d2 = orient(a, b, q)
    d3 = orient(p, q, a)
    d4 = orient(p, q, b)
    return (((d1 > eps) & (d2 < -eps)) | ((d1 < -eps) & (d2 > eps))) & (
        ((d3 > eps) & (d4 < -eps)) | ((d3 < -eps) & (d4 > eps))
    )


def line_of_sight(p: np.ndarray, q: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(K,) bool: segment p[i]->q[i] crosses no wall."""
    return ~segments_cross(np.asarray(p, float), np.asarray(q, float), walls).any(axis=1)


def ray_hit(origin: np.ndarray, headings: np.ndarray, walls: np.ndarray, max_dist: float) -> np.ndarray:
    """Distance along each heading from ``origin`` (2,) to the first wall, capped at ``max_dist``."""
    d = np.stack([np.sin(headings), np.cos(headings)], axis=1)  # (R, 2)
    a = walls[:, 0:2]
    e = walls[:, 2:4] - a  # (M, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (R, M)
    w = a[None, :, :] - origin[None, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
        s = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 1e-6) & (s >= 0) & (s <= 1)
    t = np.where(ok, t, np.inf)
    return np.minimum(t.min(axis=1), max_dist)


def turn_word(delta: float) -> str:
    """Classify a heading change (radians, negative = left) as one of the turn kinds the text uses."""
    deg = math.degrees(delta)
    if abs(deg) < 30:
        return "straight"
    side = "left" if deg < 0 else "right"
    if abs(deg) < 65:
        return f"slight_{side}"
    if abs(deg) < 140:
        return side
    return "around"


def side_word(delta: float) -> str:
    """Where something at relative heading ``delta`` lies: ahead / left / right / behind."""
    deg = math.degrees(delta)
    if abs(deg) <= 35:
        return "ahead"
    if abs(deg) >= 145:
        return "behind"
    return "left" if deg < 0 else "right"
