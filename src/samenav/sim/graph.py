"""Navigation graphs of the Matterport3D connectivity files, with all-pairs shortest paths as arrays.

A scan's graph is read once from ``{scan}_connectivity.json`` (docs/formats.md): only ``included`` viewpoints are
nodes, edge i-j exists iff ``included[i] and unobstructed[j] and included[j]`` and must be symmetric, edges weigh
their 3D Euclidean length, positions are ``pose[3], pose[7], pose[11]``. Distances and next hops for every pair are
computed once per scan (vectorised Floyd–Warshall), so metrics, the expert and the environment only index arrays.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["Connectivity", "ConnectivityError", "NavGraph", "all_pairs_shortest_paths", "connectivity_records"]


class ConnectivityError(ValueError):
    """A malformed connectivity file; the message names the file and the offending entry or field."""


def all_pairs_shortest_paths(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shortest distances and next hops of a weighted graph given as a dense (N, N) matrix (inf = no edge).

    Returns ``dist`` (N, N) float64 and ``next_hop`` (N, N) int32, ``next_hop[i, j]`` being the node after ``i`` on a
    shortest path to ``j`` (-1 when unreachable). Distances are finally re-summed edge by edge from the source along
    the chosen paths, the order in which Dijkstra (networkx, used by the reference evaluations) adds them, so the
    metrics agree with the reference to the last bit rather than to Floyd–Warshall's rounding.
    """
    n = weights.shape[0]
    dist = np.array(weights, dtype=np.float64)
    np.fill_diagonal(dist, 0.0)
    next_hop = np.where(np.isfinite(dist), np.arange(n, dtype=np.int32)[None, :], -1).astype(np.int32)
    via, better = np.empty_like(dist), np.empty(dist.shape, dtype=bool)
    for k in range(n):  # in place, into preallocated buffers: ~2x faster than np.where per k
        np.add(dist[:, k, None], dist[None, k, :], out=via)
        np.less(via, dist, out=better)
        if better.any():
            np.copyto(dist, via, where=better)
            np.copyto(next_hop, next_hop[:, k, None], where=better)
    # re-sum along the paths, source first: at most N-1 vectorised hops
    src, dst = np.nonzero(np.isfinite(dist))
    cur, total = src.copy(), np.zeros(len(src))
    active = cur != dst
    while active.any():
        idx = np.nonzero(active)[0]
        nxt = next_hop[cur[idx], dst[idx]]
        total[idx] += weights[cur[idx], nxt]
        cur[idx] = nxt
        active[idx] = nxt != dst[idx]
    dist[src, dst] = total
    return dist, next_hop


def connectivity_records(
    viewpoints: Sequence[str],
    positions: np.ndarray,
    adjacency: np.ndarray,
    *,
    included: Sequence[bool] | None = None,
    heights: Sequence[float] | None = None,
) -> list[dict]:
    """The JSON entries of a ``{scan}_connectivity.json`` (the inverse of ``NavGraph.from_json``).

    Poses are identity rotations translated to ``positions``; ``visible`` mirrors ``unobstructed``.
    """
    n = len(viewpoints)
    positions = np.asarray(positions, dtype=np.float64).reshape(n, 3)
    unobstructed = np.asarray(adjacency, dtype=bool).reshape(n, n)
    records = []
    for i, vp in enumerate(viewpoints):
        x, y, z = positions[i].tolist()
        row = [bool(v) and j != i for j, v in enumerate(unobstructed[i])]
        records.append({
            "image_id": vp,
            "pose": [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0],
            "height": 1.5 if heights is None else float(heights[i]),
            "included": True if included is None else bool(included[i]),
            "visible": row,
            "unobstructed": row,
        })  # fmt: skip
    return records


class NavGraph:
    """The navigation graph of one scan.

    Attributes:
        scan: scan id.
        viewpoints: viewpoint ids, node ``i`` is ``viewpoints[i]`` (included viewpoints only, file order).
        index: viewpoint id -> node index.
        positions: (N, 3) camera positions in metres (z up).
        heights: (N,) camera height above the floor.
        adjacency: (N, N) bool, symmetric.
        weights: (N, N) edge lengths in metres, inf where there is no edge (0 on the diagonal).
        dist: (N, N) shortest-path distances (inf between disconnected components).
        next_hop: (N, N) int32 next node on a shortest path (-1 when unreachable).
    """

    def __init__(
        self,
        scan: str,
        viewpoints: Sequence[str],
        positions: np.ndarray,
        adjacency: np.ndarray,
        heights: np.ndarray | None = None,
    ) -> None:
        self.scan = scan
        self.viewpoints = list(viewpoints)
        self.index = {vp: i for i, vp in enumerate(self.viewpoints)}
        n = len(self.viewpoints)
        if len(self.index) != n:
            raise ConnectivityError(f"scan {scan}: duplicated viewpoint ids")
        self.positions = np.asarray(positions, dtype=np.float64).reshape(n, 3)
        self.heights = np.zeros(n) if heights is None else np.asarray(heights, dtype=np.float64).reshape(n)
        adjacency = np.asarray(adjacency, dtype=bool).reshape(n, n).copy()
        np.fill_diagonal(adjacency, False)
        asym = np.argwhere(adjacency != adjacency.T)
        if len(asym):
            i, j = asym[0]
            raise ConnectivityError(
                f"scan {scan}: asymmetric edge {self.viewpoints[i]} -> {self.viewpoints[j]} "
                f"(no edge back; {len(asym) // 2 or 1} asymmetric pair(s))"
            )
        self.adjacency = adjacency
        self.weights = np.full((n, n), np.inf)
        np.fill_diagonal(self.weights, 0.0)
        pos = self.positions.tolist()
        for i, j in zip(*np.nonzero(adjacency)):
            # Python floats in the reference's order of operations, so lengths match it bit for bit
            (x1, y1, z1), (x2, y2, z2) = pos[i], pos[j]
            self.weights[i, j] = ((x1 - x2) ** 2 + (y1 - y2) ** 2 + (z1 - z2) ** 2) ** 0.5
        self.dist, self.next_hop = all_pairs_shortest_paths(self.weights)
        self._neighbors = [np.flatnonzero(row) for row in adjacency]
        # shared by every episode: nobody may edit them in place
        for arr in (self.positions, self.heights, self.adjacency, self.weights, self.dist, self.next_hop):
            arr.setflags(write=False)
        for arr in self._neighbors:
            arr.setflags(write=False)

    def to_records(self) -> list[dict]:
        """This graph as connectivity JSON entries."""
        return connectivity_records(self.viewpoints, self.positions, self.adjacency, heights=self.heights.tolist())

    @classmethod
    def from_json(cls, path: str | Path, scan: str | None = None) -> NavGraph:
        """Read ``{scan}_connectivity.json``; errors name the file, the entry and the field."""
        path = Path(path)
        scan = scan or path.name.removesuffix("_connectivity.json")
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ConnectivityError(f"{path}: connectivity file not found (scan {scan})") from None
        except json.JSONDecodeError as err:
            raise ConnectivityError(f"{path}: not valid JSON ({err})") from None
        if not isinstance(data, list) or not data:
            raise ConnectivityError(f"{path}: expected a non-empty JSON list of viewpoints")
        n = len(data)
        ids, poses, heights, included, unobstructed = [], [], [], [], []
        for k, entry in enumerate(data):
            where = f"{path}: entry {k}"
            if not isinstance(entry, dict):
                raise ConnectivityError(f"{where}: expected an object")
            for key in ("image_id", "pose", "included", "unobstructed"):
                if key not in entry:
                    raise ConnectivityError(f"{where}: missing field '{key}'")
            where = f"{path}: entry {k} (image_id {entry['image_id']})"
            pose = entry["pose"]
            if not isinstance(pose, list) or len(pose) != 16:
                size = len(pose) if isinstance(pose, list) else type(pose).__name__
                raise ConnectivityError(f"{where}: field 'pose' must be 16 floats (4x4 row-major), got {size}")
            unob = entry["unobstructed"]
            if not isinstance(unob, list) or len(unob) != n:
                size = len(unob) if isinstance(unob, list) else type(unob).__name__
                raise ConnectivityError(f"{where}: field 'unobstructed' must list {n} bools, got {size}")
            if "visible" in entry and (not isinstance(entry["visible"], list) or len(entry["visible"]) != n):
                raise ConnectivityError(f"{where}: field 'visible' must list {n} bools")
            ids.append(str(entry["image_id"]))
            poses.append(pose)
            heights.append(entry.get("height", 0.0))
            included.append(bool(entry["included"]))
            unobstructed.append(unob)
        try:
            pose_arr = np.asarray(poses, dtype=np.float64)
            unob_arr = np.asarray(unobstructed, dtype=bool)
            height_arr = np.asarray(heights, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ConnectivityError(f"{path}: non-numeric 'pose', 'height' or 'unobstructed' ({err})") from None
        inc = np.asarray(included, dtype=bool)
        adjacency = inc[:, None] & unob_arr & inc[None, :]
        keep = np.flatnonzero(inc)
        adjacency = adjacency[np.ix_(keep, keep)]
        asym = np.argwhere(adjacency != adjacency.T)
        if len(asym):
            i, j = keep[asym[0]]
            raise ConnectivityError(
                f"{path}: asymmetric edge: entry {i} ({ids[i]}) lists {ids[j]} as unobstructed but entry {j} "
                f"({ids[j]}) does not list {ids[i]}"
            )
        return cls(
            scan,
            [ids[i] for i in keep],
            pose_arr[keep][:, [3, 7, 11]],
            adjacency,
            heights=height_arr[keep],
        )

    # --- lookups -------------------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.viewpoints)

    def __contains__(self, vp: object) -> bool:
        return vp in self.index

    def __repr__(self) -> str:
        return f"NavGraph(scan={self.scan!r}, viewpoints={len(self)}, edges={int(self.adjacency.sum()) // 2})"

    def idx(self, vp: str | int) -> int:
        """Node index of a viewpoint id (ints pass through); KeyError naming the scan otherwise."""
        if isinstance(vp, int | np.integer):
            return int(vp)
        try:
            return self.index[vp]
        except KeyError:
            raise KeyError(f"viewpoint {vp!r} is not in scan {self.scan}") from None

    def neighbors(self, i: int | str) -> np.ndarray:
        """Indices of the navigable neighbours of node ``i`` (ascending)."""
        return self._neighbors[self.idx(i)]

    def distance(self, a: str | int, b: str | int) -> float:
        return float(self.dist[self.idx(a), self.idx(b)])

    def is_edge(self, a: str | int, b: str | int) -> bool:
        return bool(self.adjacency[self.idx(a), self.idx(b)])

    def edge_length(self, a: str | int, b: str | int) -> float:
        i, j = self.idx(a), self.idx(b)
        if not self.adjacency[i, j]:
            raise KeyError(f"no edge {self.viewpoints[i]} - {self.viewpoints[j]} in scan {self.scan}")
        return float(self.weights[i, j])

    def path_indices(self, a: str | int, b: str | int) -> list[int]:
        """Node indices of a shortest path from ``a`` to ``b``, both included."""
        i, j = self.idx(a), self.idx(b)
        if self.next_hop[i, j] < 0:
            raise ValueError(f"{self.viewpoints[j]} is unreachable from {self.viewpoints[i]} in scan {self.scan}")
        path = [i]
        while i != j:
            i = int(self.next_hop[i, j])
            path.append(i)
        return path

    def shortest_path(self, a: str | int, b: str | int) -> list[str]:
        """Viewpoint ids of a shortest path from ``a`` to ``b``, both included."""
        return [self.viewpoints[i] for i in self.path_indices(a, b)]


class Connectivity(Mapping[str, NavGraph]):
    """Scan id -> NavGraph for one connectivity folder.

    Graphs load lazily on first access and stay cached (unbounded: a 120-viewpoint scan costs ~0.3 MB, all 90 MP3D
    scans ~25 MB), so tools that touch a few scans never pay for all of them; ``preload()`` loads and validates all.
    """

    def __init__(self, directory: str | Path, scans: Iterable[str]) -> None:
        self.directory = Path(directory)
        self.scans = list(dict.fromkeys(scans))
        self._known = set(self.scans)
        self._graphs: dict[str, NavGraph] = {}

    @classmethod
    def load(cls, directory: str | Path, scans: Iterable[str] | None = None, *, lazy: bool = True) -> Connectivity:
        """Scans from ``scans`` or else from ``directory/scans.txt`` (one id a line)."""
        directory = Path(directory)
        if not directory.is_dir():
            raise ConnectivityError(f"{directory}: connectivity directory not found")
        if scans is None:
            listing = directory / "scans.txt"
            if not listing.is_file():
                raise ConnectivityError(f"{listing}: not found (one scan id per line)")
            scans = [line.strip() for line in listing.read_text().splitlines() if line.strip()]
        conn = cls(directory, scans)
        for scan in conn.scans:
            if not conn.file(scan).is_file():
                raise ConnectivityError(f"{conn.file(scan)}: connectivity file of scan {scan} not found")
        if not lazy:
            conn.preload()
        return conn

    @classmethod
    def from_graphs(cls, graphs: Iterable[NavGraph]) -> Connectivity:
        """An in-memory Connectivity (tests, procedural worlds)."""
        graphs = list(graphs)
        conn = cls(".", [g.scan for g in graphs])
        conn._graphs = {g.scan: g for g in graphs}
        return conn

    def file(self, scan: str) -> Path:
        return self.directory / f"{scan}_connectivity.json"

    def preload(self) -> Connectivity:
        for scan in self.scans:
            self[scan]
        return self

    def __getitem__(self, scan: str) -> NavGraph:
        graph = self._graphs.get(scan)
        if graph is None:
            if scan not in self._known:
                raise KeyError(f"scan {scan!r} is not in the connectivity of {self.directory}")
            graph = self._graphs[scan] = NavGraph.from_json(self.file(scan), scan)
        return graph

    def __contains__(self, scan: object) -> bool:
        return scan in self._known

    def __iter__(self) -> Iterator[str]:
        return iter(self.scans)

    def __len__(self) -> int:
        return len(self.scans)

    def __repr__(self) -> str:
        return f"Connectivity({str(self.directory)!r}, scans={len(self)}, loaded={len(self._graphs)})"
