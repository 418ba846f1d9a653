"""Walls as 2D segments: proper crossings, line of sight and ray casts, vectorised over segments and walls.

One floor's walls are an (M, 4) array of ``x0, y0, x1, y1`` with door gaps left out, so these three functions are
all the collision and occlusion a house needs: the world's camera and house use them for what a view sees, the
continuous environment for where the agent may walk and what its depth rays hit. Headings are MatterSim's (0 faces
+y, clockwise seen from above). Here in ``samenav.sim`` so that the simulator does not depend on the world.
"""

from __future__ import annotations

import numpy as np

__all__ = ["line_of_sight", "ray_hit", "segments_cross"]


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
