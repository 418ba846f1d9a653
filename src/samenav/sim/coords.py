"""Habitat <-> MatterSim coordinates and headings, for every place that meets VLN-CE / Habitat files.

Habitat is y up with -z forward; MatterSim (and samenav) z up, heading 0 facing +y and growing clockwise seen from
above: MatterSim (x, y, z) = Habitat (x, -z, y), and a heading is a yaw quaternion (x, y, z, w) about Habitat's +y
axis with the opposite sense. The readers of R2R-CE / ObjectNav-CE, the world that writes those files, the
continuous environment and the Habitat adapter all convert with these, so the sign conventions live in one place.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["from_habitat", "habitat_heading", "habitat_rotation", "to_habitat"]


def from_habitat(p: Sequence[float]) -> np.ndarray:
    """Habitat (x, y_up, z) -> MatterSim (x, y, z_up)."""
    x, y, z = (float(v) for v in p)
    return np.array([x, -z, y])


def to_habitat(p: Sequence[float]) -> list[float]:
    """MatterSim (x, y, z_up) -> Habitat (x, y_up, z), rounded to 0.1 mm as the episode files store them."""
    x, y, z = (float(v) for v in p)
    return [round(x, 4), round(z, 4), round(-y, 4)]


def habitat_heading(rotation: Sequence[float]) -> float:
    """MatterSim heading of a Habitat agent rotation (a yaw about +y), in [0, 2 pi)."""
    _, qy, _, qw = rotation
    return (-2.0 * math.atan2(qy, qw)) % (2.0 * math.pi)


def habitat_rotation(heading: float) -> list[float]:
    """(x, y, z, w) quaternion of a MatterSim heading as a rotation about Habitat's +y axis."""
    theta = -heading  # clockwise MatterSim heading = negative rotation about the up axis
    return [0.0, round(math.sin(theta / 2), 6), 0.0, round(math.cos(theta / 2), 6)]
