"""The batched discrete environment that replaces MatterSim for graph-based agents.

Each element of a batch sits at a viewpoint with a heading; ``step`` teleports it to any viewpoint of its scan along
the shortest path (DUET's global actions jump to far frontier nodes, backtracking included), and every traversed
viewpoint lands in ``trajectories`` in the submission format, so TL and nDTW see the whole executed path.

What depends only on the viewpoint (neighbours, their absolute heading/elevation, pointId, distance, position) is
computed once per (scan, viewpoint) and cached; a step only subtracts the agent heading.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from samenav.episode import Episode
from samenav.sim import geometry as geo
from samenav.sim.features import FeatureStore, ObjectStore
from samenav.sim.graph import NavGraph

__all__ = [
    "Candidate",
    "NavBatchEnv",
    "Observation",
    "StaticCandidates",
    "TrajectoryError",
    "static_candidates",
    "validate_trajectory",
]


@dataclass(frozen=True, eq=False)
class Candidate:
    """A navigable neighbour of the current viewpoint."""

    viewpoint: str
    point_id: int  # the view (0..35) it is seen in
    rel_heading: float  # relative to the agent heading, [-pi, pi)
    rel_elevation: float
    distance: float  # metres (edge length)
    position: np.ndarray  # (3,)


@dataclass(eq=False)
class Observation:
    """What the agent perceives at one viewpoint; arrays are read-only views into caches."""

    scan: str
    viewpoint: str
    heading: float
    elevation: float
    position: np.ndarray  # (3,)
    view_feats: np.ndarray  # (36, D)
    view_angles: np.ndarray  # (36, A) relative to the agent heading/elevation
    candidates: list[Candidate]
    obj_feats: np.ndarray | None = None  # (K, D_obj); None when the task has no object store
    obj_angles: np.ndarray | None = None  # (K, A)
    obj_boxes: np.ndarray | None = None  # (K, 3)
    obj_ids: tuple[str, ...] = ()
    obj_directions: np.ndarray | None = None  # (K, 2) absolute heading/elevation (SOON's predicted direction)


@dataclass(frozen=True, eq=False)
class StaticCandidates:
    """Heading-independent geometry of a viewpoint's neighbours, sorted by (pointId, angular offset)."""

    indices: np.ndarray  # (K,) node indices
    viewpoints: tuple[str, ...]
    headings: np.ndarray  # (K,) absolute, [0, 2pi)
    elevations: np.ndarray  # (K,)
    point_ids: np.ndarray  # (K,)
    distances: np.ndarray  # (K,) metres
    positions: np.ndarray  # (K, 3)
    slot: Mapping[int, int] = field(default_factory=dict)  # node index -> row


def static_candidates(graph: NavGraph, i: int) -> StaticCandidates:
    """The neighbours of node ``i`` with their absolute direction and pointId (vectorised over neighbours)."""
    nbrs = graph.neighbors(i)
    positions = graph.positions[nbrs]
    headings, elevations = geo.heading_elevation(positions - graph.positions[i])
    pids = geo.point_id(headings, elevations)
    offset = np.hypot(geo.wrap_angle(headings - geo.view_heading(pids)), elevations - geo.view_elevation(pids))
    order = np.lexsort((offset, pids))
    nbrs = nbrs[order]
    arrays = [headings[order], elevations[order], pids[order], graph.weights[i, nbrs], positions[order]]
    for arr in arrays:
        arr.setflags(write=False)
    return StaticCandidates(
        nbrs, tuple(graph.viewpoints[j] for j in nbrs), *arrays, slot={int(j): k for k, j in enumerate(nbrs)}
    )


@functools.lru_cache(maxsize=1024)
def _view_angles(heading: float, elevation: float, size: int) -> np.ndarray:
    feats = geo.view_angle_features(heading, elevation, size)
    feats.setflags(write=False)
    return feats


class TrajectoryError(ValueError):
    """A trajectory that is not a walk on the navigation graph."""


def validate_trajectory(graph: NavGraph, trajectory: Sequence[Any], start: str | None = None) -> list[str]:
    """The viewpoints of a trajectory, checked to be a walk on ``graph`` (consecutive repeats allowed).

    Entries may be ``[vp, heading, elevation]`` (submission format), a bare ``vp``, or a list of viewpoint ids (a
    segment of DUET's internal per-step paths), so every file the reference evaluations read is accepted.
    """
    path: list[str] = []
    for step, entry in enumerate(trajectory):
        if isinstance(entry, str):
            path.append(entry)
        elif isinstance(entry, list | tuple) and all(isinstance(x, str) for x in entry):
            path.extend(entry)  # a DUET segment (possibly empty: the reference's sum(path, []) skips it)
        elif isinstance(entry, list | tuple) and entry and isinstance(entry[0], str):
            angles = entry[1:]
            if len(angles) != 2 or not all(isinstance(a, int | float) and not isinstance(a, bool) for a in angles):
                raise TrajectoryError(f"step {step}: expected [viewpoint, heading, elevation] with numbers for "
                                      f"heading and elevation, got {entry!r}")  # fmt: skip
            if not all(math.isfinite(a) for a in angles):
                raise TrajectoryError(f"step {step}: heading and elevation must be finite numbers, got {entry!r}")
            path.append(entry[0])
        else:
            raise TrajectoryError(f"step {step}: expected [viewpoint, heading, elevation], got {entry!r}")
    if not path:
        raise TrajectoryError("empty trajectory (it must include the start viewpoint)")
    if start is not None and path[0] != start:
        raise TrajectoryError(f"trajectory starts at {path[0]!r}, not at the episode start {start!r}")
    index = graph.index
    for step, vp in enumerate(path):
        if vp not in index:
            raise TrajectoryError(f"step {step}: viewpoint {vp!r} is not in scan {graph.scan}")
        if step and vp != path[step - 1] and not graph.adjacency[index[path[step - 1]], index[vp]]:
            raise TrajectoryError(
                f"step {step}: {path[step - 1]!r} -> {vp!r} is not an edge of scan {graph.scan} (non-adjacent jump)"
            )
    return path


class NavBatchEnv:
    """Batched teleporting environment on navigation graphs with precomputed view (and object) features.

    Args:
        graphs: scan -> NavGraph (a ``Connectivity``).
        views: view feature store.
        objects: an ObjectStore used for every episode, or a mapping task name -> ObjectStore (e.g. REVERIE and SOON
            have different object files); episodes of other tasks get ``obj_feats=None``.
        angle_feat_size: A of the angle features.
        discrete_heading: MatterSim's discretised mode (default): headings snap to the 12 view headings, and after a
            move the agent faces the view (pointId) in which it saw the viewpoint it moved to, that view's elevation
            (-30, 0 or +30 deg) included, as DUET's ``make_equiv_action`` does. False keeps the exact heading and
            elevation of the last traversed edge.
    """

    def __init__(
        self,
        graphs: Mapping[str, NavGraph],
        views: FeatureStore,
        objects: ObjectStore | Mapping[str, ObjectStore] | None = None,
        angle_feat_size: int = 4,
        discrete_heading: bool = True,
    ) -> None:
        self.graphs = graphs
        self.views = views
        self.objects = objects
        self.angle_feat_size = angle_feat_size
        self.discrete_heading = discrete_heading
        self._static: dict[tuple[str, int], StaticCandidates] = {}
        # candidate lists per (scan, node, heading, elevation): discrete headings make these few, so a step mostly
        # reuses them instead of rebuilding Candidates; bounded like every cache here
        self._cands: OrderedDict[tuple[str, int, float, float], tuple[Candidate, ...]] = OrderedDict()
        self.candidate_cache_size = 65536
        self.episodes: list[Episode] = []
        self.trajectories: list[list[list]] = []
        self._node: list[int] = []
        self._heading: list[float] = []
        self._elevation: list[float] = []
        self._obs: list[Observation] = []

    @property
    def batch_size(self) -> int:
        return len(self.episodes)

    @property
    def viewpoints(self) -> list[str]:
        """Current viewpoint of each element."""
        return [self.graphs[ep.scan].viewpoints[n] for ep, n in zip(self.episodes, self._node)]

    def candidates_of(self, scan: str, node: int) -> StaticCandidates:
        key = (scan, node)
        table = self._static.get(key)
        if table is None:
            table = self._static[key] = static_candidates(self.graphs[scan], node)
        return table

    def reset(self, episodes: Sequence[Episode]) -> list[Observation]:
        """Place each episode's agent at its start viewpoint and heading (elevation 0)."""
        self.episodes = list(episodes)
        self._node, self._heading, self._elevation, self.trajectories = [], [], [], []
        for ep in self.episodes:
            if ep.scan not in self.graphs:
                raise KeyError(f"episode {ep.instr_id}: scan {ep.scan!r} has no navigation graph")
            graph = self.graphs[ep.scan]
            if ep.start_vp not in graph:
                raise KeyError(f"episode {ep.instr_id}: start viewpoint {ep.start_vp!r} is not in scan {ep.scan}")
            heading = float(geo.snap_heading(ep.heading)) if self.discrete_heading else float(ep.heading % (2 * np.pi))
            self._node.append(graph.index[ep.start_vp])
            self._heading.append(heading)
            self._elevation.append(0.0)
            self.trajectories.append([[ep.start_vp, heading, 0.0]])
        self._obs = [self._observe(i) for i in range(self.batch_size)]
        return list(self._obs)

    def step(self, targets: Sequence[str | None]) -> list[Observation]:
        """Move each element along the shortest path to ``targets[i]`` (any viewpoint of its scan); None stays."""
        if len(targets) != self.batch_size:
            raise ValueError(f"step got {len(targets)} targets for a batch of {self.batch_size}")
        # every target is checked before any element moves, so a bad one leaves the batch (and its trajectories) intact
        paths = [None if target is None else self._path_to(i, target) for i, target in enumerate(targets)]
        for i, path in enumerate(paths):
            if path is None or len(path) == 1:
                continue
            scan = self.episodes[i].scan
            graph = self.graphs[scan]
            traj = self.trajectories[i]
            for a, b in itertools.pairwise(path):
                table = self.candidates_of(scan, a)
                k = table.slot[b]
                if self.discrete_heading:
                    heading, elevation = geo.VIEW_HEADINGS[table.point_ids[k]], geo.VIEW_ELEVATIONS[table.point_ids[k]]
                else:
                    heading, elevation = table.headings[k], table.elevations[k]
                traj.append([graph.viewpoints[b], float(heading), float(elevation)])
            self._node[i], self._heading[i], self._elevation[i] = path[-1], traj[-1][1], traj[-1][2]
            self._obs[i] = self._observe(i)
        return list(self._obs)

    def _path_to(self, i: int, target: str) -> list[int]:
        ep = self.episodes[i]
        graph = self.graphs[ep.scan]
        if target not in graph.index:
            raise KeyError(
                f"step: element {i} (episode {ep.instr_id}): target viewpoint {target!r} is not in scan {ep.scan}"
            )
        if graph.next_hop[self._node[i], graph.index[target]] < 0:
            raise ValueError(
                f"step: element {i} (episode {ep.instr_id}): target viewpoint {target!r} is unreachable from "
                f"{graph.viewpoints[self._node[i]]!r} in scan {ep.scan}"
            )
        return graph.path_indices(self._node[i], target)

    def _candidates(self, scan: str, node: int, heading: float, elevation: float) -> tuple[Candidate, ...]:
        key = (scan, node, heading, elevation)
        hit = self._cands.get(key)
        if hit is not None:
            self._cands.move_to_end(key)
            return hit
        table = self.candidates_of(scan, node)
        rel_h = geo.wrap_angle(table.headings - heading).tolist()
        rel_e = (table.elevations - elevation).tolist()
        cands = tuple(
            Candidate(table.viewpoints[k], int(table.point_ids[k]), rel_h[k], rel_e[k],
                      float(table.distances[k]), table.positions[k])
            for k in range(len(rel_h))
        )  # fmt: skip
        self._cands[key] = cands
        if len(self._cands) > self.candidate_cache_size:
            self._cands.popitem(last=False)
        return cands

    def _observe(self, i: int) -> Observation:
        ep, node, heading, elevation = self.episodes[i], self._node[i], self._heading[i], self._elevation[i]
        graph = self.graphs[ep.scan]
        vp = graph.viewpoints[node]
        candidates = self._candidates(ep.scan, node, heading, elevation)
        obs = Observation(
            scan=ep.scan,
            viewpoint=vp,
            heading=heading,
            elevation=elevation,
            position=graph.positions[node],
            view_feats=self.views[ep.scan, vp],
            view_angles=_view_angles(heading, elevation, self.angle_feat_size),
            candidates=list(candidates),
        )
        store = self.objects.get(ep.task) if isinstance(self.objects, Mapping) else self.objects
        if store is not None:
            objs = store[ep.scan, vp]
            obs.obj_feats, obs.obj_boxes, obs.obj_ids = objs.feats, objs.boxes, objs.ids
            obs.obj_angles = objs.angles(heading, elevation, self.angle_feat_size)
            obs.obj_directions = objs.directions
        return obs
