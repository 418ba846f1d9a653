"""Geodesic (shortest free-space) distances in a house, for the R2R-CE metrics.

Habitat measures NE / SPL with navmesh geodesics; here free space is a grid per floor (cells whose centre keeps
``agent_radius`` from every wall), searched with Dijkstra over a 16-neighbour stencil (straight, diagonal and
knight moves; corner cutting forbidden), which overestimates a straight line by at most 2.8 %. Floors are joined at
each flight's stair pad by an edge of one floor height. Two points on the same floor that see each other get their
exact straight-line distance instead. Distance fields are computed per source cell and kept in a bounded LRU cache
(reference paths share viewpoints across instructions).
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from samenav.sim.continuous.space import HouseSpace

__all__ = ["GeodesicGrid"]

log = logging.getLogger(__name__)

# (dy, dx) half-stencil; the intermediate cells a move must keep free (no corner cutting)
_STENCIL: tuple[tuple[int, int, tuple[tuple[int, int], ...]], ...] = (
    (0, 1, ()),
    (1, 0, ()),
    (1, 1, ((0, 1), (1, 0))),
    (1, -1, ((0, -1), (1, 0))),
    (1, 2, ((0, 1), (1, 1))),
    (2, 1, ((1, 0), (1, 1))),
    (1, -2, ((0, -1), (1, -1))),
    (2, -1, ((1, 0), (1, -1))),
)


class GeodesicGrid:
    """Free-space grid of all floors of one house and geodesic distances between floor points.

    A point is ``(x, y, floor)``; arrays of points are ``xy (K, 2)`` plus ``floors (K,)``.
    """

    def __init__(self, space: HouseSpace, cell: float = 0.1, cache_size: int = 64) -> None:
        self.space = space
        self.cell = float(cell)
        x0, y0, x1, y1 = space.bounds
        self.origin = np.array([x0 - 2 * cell, y0 - 2 * cell])
        self.width = math.ceil((x1 - x0) / cell) + 4
        self.height = math.ceil((y1 - y0) / cell) + 4
        self.per_floor = self.width * self.height
        cy, cx = np.mgrid[0 : self.height, 0 : self.width]
        centers = self.origin + (np.stack([cx, cy], -1).reshape(-1, 2) + 0.5) * cell
        self.free = np.stack([self._free_cells(f, centers) for f in range(space.num_floors)])  # (F, H, W)
        # nearest free cell of every cell (points just inside a wall's margin snap to it)
        self._snap = np.stack([self._nearest_free(self.free[f]) for f in range(space.num_floors)])  # (F, H, W)
        self.graph = self._build()
        self.cache_size = cache_size
        self._fields: OrderedDict[int | bytes, np.ndarray] = OrderedDict()
        self._warned = False

    # -- construction -------------------------------------------------------------------------------------------
    def _free_cells(self, floor: int, centers: np.ndarray) -> np.ndarray:
        return (self.space.clearance_fast(floor, centers) >= self.space.agent_radius).reshape(self.height, self.width)

    def _build(self) -> coo_matrix:
        h, w = self.height, self.width
        rows, cols, weights = [], [], []
        for f in range(self.space.num_floors):
            free = self.free[f]
            base = f * self.per_floor
            for dy, dx, via in _STENCIL:
                ok = free.copy()
                ok &= _shifted(free, dy, dx)
                for vy, vx in via:
                    ok &= _shifted(free, vy, vx)
                ys, xs = np.nonzero(ok)
                rows.append(base + ys * w + xs)
                cols.append(base + (ys + dy) * w + (xs + dx))
                weights.append(np.full(len(ys), self.cell * math.hypot(dy, dx)))
        for flight in self.space.flights:  # stairs: the pad centre cell on both floors
            a = self.node(np.array(flight.center), flight.lower)
            b = self.node(np.array(flight.center), flight.lower + 1)
            rows.append(np.array([a]))
            cols.append(np.array([b]))
            weights.append(np.array([self.space.floor_height]))
        n = self.space.num_floors * h * w
        r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
        return coo_matrix((v, (r, c)), shape=(n, n)).tocsr()

    @staticmethod
    def _nearest_free(free: np.ndarray) -> np.ndarray:
        if not free.any():
            return np.arange(free.size).reshape(free.shape)
        _, (iy, ix) = ndimage.distance_transform_edt(~free, return_indices=True)
        return iy * free.shape[1] + ix

    # -- lookups ------------------------------------------------------------------------------------------------
    def node(self, xy: np.ndarray, floor: int) -> int:
        return int(self.nodes(np.asarray(xy).reshape(1, 2), np.array([floor]))[0])

    def nodes(self, xy: np.ndarray, floors: np.ndarray) -> np.ndarray:
        """Graph node (nearest free cell on the point's floor) of each point."""
        ij = np.floor((np.asarray(xy, dtype=np.float64).reshape(-1, 2) - self.origin) / self.cell).astype(np.int64)
        ix = np.clip(ij[:, 0], 0, self.width - 1)
        iy = np.clip(ij[:, 1], 0, self.height - 1)
        floors = np.asarray(floors, dtype=np.int64).reshape(-1)
        return floors * self.per_floor + self._snap[floors, iy, ix]

    def field(self, xy: np.ndarray, floor: int) -> np.ndarray:
        """Geodesic distance from the point to every grid node (float32, inf where unreachable)."""
        src = self.node(xy, floor)
        hit = self._fields.get(src)
        if hit is not None:
            self._fields.move_to_end(src)
            return hit
        dist = dijkstra(self.graph, directed=False, indices=src).astype(np.float32)
        self._fields[src] = dist
        if len(self._fields) > self.cache_size:
            self._fields.popitem(last=False)
        return dist

    def distances_to(self, xy: np.ndarray, floors: np.ndarray, target_xy: np.ndarray, target_floor: int) -> np.ndarray:
        """(K,) geodesic distances from points to one target (exact straight lines where they see each other)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        floors = np.asarray(floors, dtype=np.int64).reshape(-1)
        target_xy = np.asarray(target_xy, dtype=np.float64).reshape(2)
        out = self.field(target_xy, target_floor)[self.nodes(xy, floors)].astype(np.float64)
        same = np.flatnonzero(floors == target_floor)
        if len(same):
            los = self.space.line_of_sight(target_floor, xy[same], np.repeat(target_xy[None], len(same), 0))
            straight = np.linalg.norm(xy[same] - target_xy[None], axis=1)
            out[same[los]] = straight[los]
        bad = ~np.isfinite(out)
        if bad.any():  # a pocket the grid cannot reach: fall back to the straight line, loudly once
            if not self._warned:
                log.warning("scan %s: %d point(s) unreachable on the free-space grid; using straight-line distances",
                            self.space.scan, int(bad.sum()))  # fmt: skip
                self._warned = True
            dz = (floors[bad] - target_floor) * self.space.floor_height
            out[bad] = np.sqrt(((xy[bad] - target_xy[None]) ** 2).sum(1) + dz**2)
        return out

    def set_field(self, xy: np.ndarray, floors: np.ndarray) -> np.ndarray:
        """Geodesic distance from the nearest of many points (one multi-source Dijkstra; ObjectNav's view points)."""
        sources = np.unique(self.nodes(xy, floors))
        key = sources.tobytes()
        hit = self._fields.get(key)
        if hit is not None:
            self._fields.move_to_end(key)
            return hit
        dist = dijkstra(self.graph, directed=False, indices=sources, min_only=True).astype(np.float32)
        self._fields[key] = dist
        if len(self._fields) > self.cache_size:
            self._fields.popitem(last=False)
        return dist

    def distances_to_set(self, xy: np.ndarray, floors: np.ndarray, target_xy: np.ndarray, target_floors: np.ndarray,
                         nearest: int = 16) -> np.ndarray:  # fmt: skip
        """(K,) geodesic distances from points to the nearest of a set of targets: the grid's multi-source field,
        and the exact straight line to each point's ``nearest`` (Euclidean) targets of its floor that it sees (exact
        wherever the nearest targets are in sight, e.g. for a 0.1 m success radius, below the grid's resolution)."""
        from scipy.spatial import cKDTree

        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        floors = np.asarray(floors, dtype=np.int64).reshape(-1)
        target_xy = np.asarray(target_xy, dtype=np.float64).reshape(-1, 2)
        target_floors = np.asarray(target_floors, dtype=np.int64).reshape(-1)
        if not len(target_xy):
            raise ValueError(f"scan {self.space.scan}: no targets to measure a distance to")
        out = self.set_field(target_xy, target_floors)[self.nodes(xy, floors)].astype(np.float64)
        for f in np.unique(floors).tolist():
            tsel = np.flatnonzero(target_floors == f)
            psel = np.flatnonzero(floors == f)
            if not len(tsel):
                continue
            k = min(int(nearest), len(tsel))
            _, idx = cKDTree(target_xy[tsel]).query(xy[psel], k=k)
            idx = np.asarray(idx, dtype=np.int64).reshape(len(psel), k)
            pi, tj = np.repeat(psel, k), tsel[idx.reshape(-1)]
            los = self.space.line_of_sight(f, xy[pi], target_xy[tj])
            straight = np.hypot(*(xy[pi] - target_xy[tj]).T)
            np.minimum.at(out, pi[los], straight[los])
        bad = ~np.isfinite(out)
        if bad.any():  # a pocket the grid cannot reach: the straight line to the nearest target, loudly once
            if not self._warned:
                log.warning("scan %s: %d point(s) unreachable on the free-space grid; using straight-line distances",
                            self.space.scan, int(bad.sum()))  # fmt: skip
                self._warned = True
            for i in np.flatnonzero(bad):
                dz = (target_floors - floors[i]) * self.space.floor_height
                out[i] = float(np.sqrt(((target_xy - xy[i]) ** 2).sum(1) + dz**2).min())
        return out

    def distance(self, a: tuple[float, float, int], b: tuple[float, float, int]) -> float:
        return float(self.distances_to(np.array([a[:2]]), np.array([a[2]]), np.array(b[:2]), int(b[2]))[0])

    def pairwise(self, xy: np.ndarray, floors: np.ndarray, ref_xy: np.ndarray, ref_floors: np.ndarray) -> np.ndarray:
        """(K, R) geodesic distances between points and reference points."""
        ref_xy = np.asarray(ref_xy, dtype=np.float64).reshape(-1, 2)
        cols = [self.distances_to(xy, floors, ref_xy[j], int(ref_floors[j])) for j in range(len(ref_xy))]
        return np.stack(cols, axis=1) if cols else np.zeros((len(xy), 0))


def _shifted(a: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """``out[y, x] = a[y + dy, x + dx]`` (False outside)."""
    out = np.zeros_like(a)
    h, w = a.shape
    ys = slice(max(0, -dy), min(h, h - dy))
    xs = slice(max(0, -dx), min(w, w - dx))
    yd = slice(max(0, dy), min(h, h + dy))
    xd = slice(max(0, dx), min(w, w + dx))
    out[ys, xs] = a[yd, xd]
    return out
