"""All-pairs shortest paths of a house graph (numpy Floyd–Warshall with next hops) and path sampling helpers.

The generator samples thousands of start/goal pairs per house, so it precomputes the whole distance matrix once
(N <= a few hundred viewpoints) instead of running a search per episode.
"""

from __future__ import annotations

import itertools

import numpy as np

from samenav.world.house import House


class HouseGraph:
    """Distances (metres), hop counts and shortest paths between a house's viewpoints."""

    def __init__(self, house: House) -> None:
        self.house = house
        n = house.num_viewpoints
        diff = house.pos[:, None, :] - house.pos[None, :, :]
        length = np.sqrt((diff**2).sum(-1))
        dist = np.where(house.adj, length, np.inf)
        np.fill_diagonal(dist, 0.0)
        nxt = np.where(house.adj, np.arange(n)[None, :], -1)
        np.fill_diagonal(nxt, np.arange(n))
        hops = house.adj.astype(np.int32)
        for k in range(n):
            via = dist[:, k : k + 1] + dist[k : k + 1, :]
            better = via < dist - 1e-12
            dist = np.where(better, via, dist)
            nxt = np.where(better, nxt[:, k : k + 1], nxt)
            hops = np.where(better, hops[:, k : k + 1] + hops[k : k + 1, :], hops)
        self.dist = dist
        self.next = nxt
        self.hops = hops  # edges along the (distance-)shortest path
        self.edge_length = np.where(house.adj, length, 0.0)
        self._next = nxt.tolist()  # Python lists: path() is called for every sampled episode
        self._edge = self.edge_length.tolist()

    def path(self, s: int, t: int) -> list[int]:
        nxt = self._next
        out = [s]
        while out[-1] != t:
            out.append(nxt[out[-1]][t])
        return out

    def length(self, path: list[int]) -> float:
        return float(sum(self._edge[a][b] for a, b in itertools.pairwise(path)))

    def neighbors(self, v: int) -> np.ndarray:
        return np.flatnonzero(self.house.adj[v])
