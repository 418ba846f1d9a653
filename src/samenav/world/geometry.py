"""Plane geometry for the generator: MatterSim headings, the camera's view grid, turn and side words.

Conventions (MatterSim): z up, heading 0 faces +y and grows clockwise seen from above (90 deg faces +x),
elevation positive looking up. Wall crossings, line of sight and ray casts are the simulator's
(``samenav.sim.walls``): the continuous environment needs them too, and the world builds on sim, not the reverse.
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
