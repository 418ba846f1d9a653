"""MatterSim's discretised view geometry (docs/formats.md), vectorised.

36 views = 12 headings x 3 elevations, ``view_index = heading_step + 12 * row``; row 0 looks 30 deg down, row 1 at
the horizon, row 2 30 deg up. Heading 0 faces +y and grows turning right (clockwise seen from above), so a point at
offset (dx, dy, dz) lies at heading ``atan2(dx, dy)`` and elevation ``atan2(dz, hypot(dx, dy))``.
Every function accepts scalars or arrays and broadcasts.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ELEVATION_INCREMENT",
    "HEADING_INCREMENT",
    "IMAGE_HEIGHT",
    "IMAGE_WIDTH",
    "NUM_HEADINGS",
    "NUM_VIEWS",
    "VFOV",
    "VIEW_ELEVATIONS",
    "VIEW_HEADINGS",
    "angle_feature",
    "heading_elevation",
    "point_id",
    "relative_angles",
    "snap_heading",
    "view_angle_features",
    "view_elevation",
    "view_heading",
    "wrap_angle",
]

NUM_HEADINGS = 12
NUM_VIEWS = 36
HEADING_INCREMENT = math.radians(30)
ELEVATION_INCREMENT = math.radians(30)
IMAGE_WIDTH, IMAGE_HEIGHT, VFOV = 640, 480, math.radians(60)


def view_heading(ix: int | np.ndarray) -> float | np.ndarray:
    """Absolute heading of view ``ix`` (radians, [0, 2pi))."""
    return (np.asarray(ix) % NUM_HEADINGS) * HEADING_INCREMENT


def view_elevation(ix: int | np.ndarray) -> float | np.ndarray:
    """Elevation of view ``ix``: -30, 0 or +30 degrees in radians."""
    return (np.asarray(ix) // NUM_HEADINGS - 1) * ELEVATION_INCREMENT


VIEW_HEADINGS: np.ndarray = view_heading(np.arange(NUM_VIEWS))
VIEW_ELEVATIONS: np.ndarray = view_elevation(np.arange(NUM_VIEWS))
VIEW_HEADINGS.setflags(write=False)
VIEW_ELEVATIONS.setflags(write=False)


def wrap_angle(x: float | np.ndarray) -> float | np.ndarray:
    """Map angles to [-pi, pi)."""
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi


def heading_elevation(offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute heading in [0, 2pi) and elevation of offsets (..., 3) = target - origin."""
    offset = np.asarray(offset, dtype=np.float64)
    dx, dy, dz = offset[..., 0], offset[..., 1], offset[..., 2]
    return np.arctan2(dx, dy) % (2 * np.pi), np.arctan2(dz, np.hypot(dx, dy))


def point_id(heading: float | np.ndarray, elevation: float | np.ndarray) -> np.ndarray:
    """The view whose centre is closest to each direction: min sqrt(dh^2 + de^2), dh wrapped; ties -> lower index.

    This is the rule DUET applies to MatterSim's per-view navigable locations, without MatterSim.
    """
    h = np.asarray(heading, dtype=np.float64)[..., None]
    e = np.asarray(elevation, dtype=np.float64)[..., None]
    dh = wrap_angle(h - VIEW_HEADINGS)
    return np.argmin(np.hypot(dh, e - VIEW_ELEVATIONS), axis=-1)


def snap_heading(heading: float | np.ndarray) -> float | np.ndarray:
    """MatterSim's discretised heading: the nearest multiple of 30 degrees (halves round up), in [0, 2pi)."""
    step = np.floor(np.asarray(heading) % (2 * np.pi) / HEADING_INCREMENT + 0.5) % NUM_HEADINGS
    return step * HEADING_INCREMENT


def relative_angles(
    heading: float | np.ndarray,
    elevation: float | np.ndarray,
    base_heading: float | np.ndarray,
    base_elevation: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Direction relative to the agent: heading wrapped to [-pi, pi), elevation difference."""
    return wrap_angle(np.asarray(heading) - base_heading), np.asarray(elevation) - base_elevation


def angle_feature(heading: float | np.ndarray, elevation: float | np.ndarray, size: int = 4) -> np.ndarray:
    """[sin h, cos h, sin e, cos e] repeated ``size // 4`` times, shape (..., size), float32."""
    if size < 4 or size % 4:
        raise ValueError(f"angle feature size must be a positive multiple of 4, got {size}")
    h, e = np.broadcast_arrays(np.asarray(heading, dtype=np.float64), np.asarray(elevation, dtype=np.float64))
    feat = np.stack([np.sin(h), np.cos(h), np.sin(e), np.cos(e)], axis=-1).astype(np.float32)
    return np.tile(feat, (1,) * h.ndim + (size // 4,))


def view_angle_features(base_heading: float, base_elevation: float = 0.0, size: int = 4) -> np.ndarray:
    """(36, size) angle features of the 36 views relative to the agent's heading and elevation."""
    h, e = relative_angles(VIEW_HEADINGS, VIEW_ELEVATIONS, base_heading, base_elevation)
    return angle_feature(h, e, size)
