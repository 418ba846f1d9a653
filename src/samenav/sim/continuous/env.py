"""Batched continuous environment with the discrete env's interface, so the graph policy runs zero-shot.

Per element: a continuous agent (``HouseSpace``), the waypoint predictor's candidates at every high-level step and
a small topological map of the places it has been and the waypoints it has seen. ``step(targets)`` takes, like
``NavBatchEnv.step``, any node id of that map (None = stay): the controller drives along the map's shortest path,
node after node, with low-level actions (turns, 0.25 m steps, sliding, stairs), until at most
``max_low_level_steps`` actions were spent in the episode; after that the agent no longer moves.

What the policy sees (``sim.env.Observation`` / ``Candidate``):
- view features: the camera cannot render arbitrary positions, so the agent sees the stored panorama of the nearest
  viewpoint of its floor in line of sight; ``num_views=12`` (default, the paper's RGB-D rig) keeps its 12 horizon
  views, 36 the whole panorama. Angle features are relative to the agent's continuous heading.
- candidates: the waypoints (synthetic ids ``f"wp_{step}_{k}"``), each in the view that contains it; a waypoint
  within ``merge_radius`` of a node already in the map is that node (the map does not fill with duplicates).
- ``viewpoint`` is the map node the agent last drove to (``"start"`` at first), ``position`` its actual camera
  position. ``graphs`` maps each scan to a :class:`WaypointIndex`, which is what ``GraphMemory`` needs (its
  "map" distances are Euclidean along observed edges, as in DUET); pass ``graphs=env.graphs`` to ``rollout``.

``trajectories`` holds ``[node, heading, elevation]`` per traversed node (the rollout's contract); ``positions`` the
low-level path in Habitat coordinates, which :func:`add_positions` puts into submission entries for scoring.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from samenav.episode import Episode
from samenav.sim import geometry as geo
from samenav.sim.continuous.controller import go_to
from samenav.sim.continuous.space import AgentState, HouseSpace
from samenav.sim.continuous.waypoints import RayCastPredictor, WaypointConfig
from samenav.sim.continuous.world import ContinuousWorld
from samenav.sim.coords import to_habitat
from samenav.sim.env import Candidate, Observation
from samenav.sim.features import FeatureStore

__all__ = ["MAX_LOW_LEVEL_STEPS", "ContinuousNavEnv", "WaypointIndex", "add_positions"]

MAX_LOW_LEVEL_STEPS = 500
START = "start"


class _AutoIndex(dict):
    """Node id -> int, assigning the next int to an unseen id."""

    def __missing__(self, key: str) -> int:
        value = self[key] = len(self)
        return value


class WaypointIndex:
    """Stand-in for a scan's ``NavGraph`` in ``GraphMemory``: waypoint ids are not scan viewpoints."""

    def __init__(self, scan: str) -> None:
        self.scan = scan
        self.index: dict[str, int] = _AutoIndex()

    def __contains__(self, vp: object) -> bool:
        return True


class _Graphs(Mapping[str, WaypointIndex]):
    def __init__(self) -> None:
        self._by_scan: dict[str, WaypointIndex] = {}

    def __getitem__(self, scan: str) -> WaypointIndex:
        g = self._by_scan.get(scan)
        if g is None:
            g = self._by_scan[scan] = WaypointIndex(scan)
        return g

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self._by_scan)

    def __len__(self) -> int:
        return len(self._by_scan)


@dataclass
class _Node:
    xy: np.ndarray  # (2,) floor-level
    floor: int
    visited: bool = False


@dataclass
class _Element:
    """One episode's agent, map and records."""

    episode: Episode
    space: HouseSpace
    state: AgentState
    current: str = START
    t: int = 0  # high-level steps taken
    used: int = 0  # low-level actions spent
    nodes: dict[str, _Node] = field(default_factory=dict)
    edges: dict[str, dict[str, float]] = field(default_factory=dict)
    trajectory: list[list] = field(default_factory=list)
    positions: list[list[float]] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)

    def link(self, a: str, b: str) -> None:
        na, nb = self.nodes[a], self.nodes[b]
        w = float(np.hypot(*(na.xy - nb.xy))) + abs(na.floor - nb.floor) * self.space.floor_height
        self.edges.setdefault(a, {})[b] = w
        self.edges.setdefault(b, {})[a] = w

    def path(self, target: str) -> list[str]:
        """Shortest path on the map from the current node to ``target`` (Dijkstra; maps hold tens of nodes)."""
        dist, prev = {self.current: 0.0}, {}
        heap = [(0.0, self.current)]
        while heap:
            d, u = heapq.heappop(heap)
            if u == target:
                break
            if d > dist[u]:
                continue
            for v, w in self.edges.get(u, {}).items():
                if d + w < dist.get(v, math.inf):
                    dist[v], prev[v] = d + w, u
                    heapq.heappush(heap, (d + w, v))
        if target not in dist:
            raise ValueError(f"episode {self.episode.instr_id}: map node {target!r} is unreachable on the map")
        out = [target]
        while out[-1] != self.current:
            out.append(prev[out[-1]])
        return out[::-1]


class ContinuousNavEnv:
    """Batched R2R-CE environment (see the module docstring).

    Args:
        world: the continuous world (house geometry per scan).
        views: the world's view feature store (``R2R/features/...hdf5``).
        angle_feat_size: A of the angle features.
        num_views: 12 (horizon views) or 36 (whole panorama) of the nearest viewpoint.
        max_low_level_steps: low-level action budget per episode (VLN-CE: 500).
        waypoints: predictor settings (default ``WaypointConfig()``).
        merge_radius: a waypoint this close to a map node (same floor) is that node.
        predictor: what proposes the candidates: ``predict(space, floor, xy, views) -> list[Waypoint]``, ``views``
            the stored panorama the agent sees (default: the ray-cast ``RayCastPredictor(waypoints)``; the learned
            one: ``waypoint_model.LearnedPredictor.load``).
    """

    is_continuous = True

    def __init__(
        self,
        world: ContinuousWorld,
        views: FeatureStore,
        *,
        angle_feat_size: int = 4,
        num_views: int = 12,
        max_low_level_steps: int = MAX_LOW_LEVEL_STEPS,
        waypoints: WaypointConfig | None = None,
        merge_radius: float = 0.75,
        predictor: Any = None,
    ) -> None:
        if num_views not in (12, 36):
            raise ValueError(f"num_views must be 12 (horizon views) or 36 (whole panorama), got {num_views}")
        self.world = world
        self.views = views
        self.angle_feat_size = angle_feat_size
        self.num_views = num_views
        self.max_low_level_steps = int(max_low_level_steps)
        self.waypoint_cfg = waypoints or WaypointConfig()
        self.predictor = predictor if predictor is not None else RayCastPredictor(self.waypoint_cfg)
        self.merge_radius = float(merge_radius)
        self.graphs = _Graphs()
        self.episodes: list[Episode] = []
        self._elems: list[_Element] = []
        self._obs: list[Observation] = []

    # -- the NavBatchEnv interface ----------------------------------------------------------------------------
    @property
    def batch_size(self) -> int:
        return len(self.episodes)

    @property
    def trajectories(self) -> list[list[list]]:
        return [e.trajectory for e in self._elems]

    @property
    def positions(self) -> list[list[list[float]]]:
        """Low-level path of each element, Habitat floor coordinates, one entry per position change."""
        return [e.positions for e in self._elems]

    @property
    def low_level_steps(self) -> list[int]:
        return [e.used for e in self._elems]

    @property
    def states(self) -> list[AgentState]:
        return [e.state for e in self._elems]

    @property
    def viewpoints(self) -> list[str]:
        return [e.current for e in self._elems]

    def frontier(self, b: int) -> dict[str, tuple[np.ndarray, int]]:
        """Element ``b``'s map nodes not visited yet (every waypoint it was offered): id -> (floor-level xy, floor);
        ``step`` accepts any of them (the privileged followers read this)."""
        return {k: (n.xy.copy(), n.floor) for k, n in self._elems[b].nodes.items() if not n.visited}

    def reset(self, episodes: Sequence[Episode]) -> list[Observation]:
        self.episodes = list(episodes)
        self._elems = []
        for ep in self.episodes:
            space = self.world.space(ep.scan)
            state = self.world.start_state(ep)
            if not space.is_free(state.floor, state.x, state.y):
                raise ValueError(f"episode {ep.instr_id}: start position ({state.x:.2f}, {state.y:.2f}) on floor "
                                 f"{state.floor} of scan {ep.scan} is inside a wall's margin")  # fmt: skip
            el = _Element(ep, space, state)
            el.nodes[START] = _Node(state.xy, state.floor, visited=True)
            el.trajectory.append([START, state.heading, 0.0])
            self._record(el, state)
            self._elems.append(el)
        self._obs = [self._observe(el) for el in self._elems]
        return list(self._obs)

    def step(self, targets: Sequence[str | None]) -> list[Observation]:
        if len(targets) != self.batch_size:
            raise ValueError(f"step got {len(targets)} targets for a batch of {self.batch_size}")
        for b, target in enumerate(targets):  # check all before moving any
            if target is not None and target not in self._elems[b].nodes:
                raise KeyError(f"step: element {b} (episode {self.episodes[b].instr_id}): {target!r} is not a node of "
                               "its map (a waypoint id it was offered, or a place it has been)")  # fmt: skip
        for b, target in enumerate(targets):
            el = self._elems[b]
            if target is None or target == el.current:
                continue
            for node in el.path(target)[1:]:
                self._drive(el, node)
            el.t += 1
            self._obs[b] = self._observe(el)
        return list(self._obs)

    # -- internals --------------------------------------------------------------------------------------------
    def _record(self, el: _Element, state: AgentState) -> None:
        p = to_habitat(el.space.position(state, camera=False))
        if not el.positions or el.positions[-1] != p:
            el.positions.append(p)

    def _drive(self, el: _Element, node_id: str) -> None:
        node = el.nodes[node_id]
        budget = self.max_low_level_steps - el.used
        if budget > 0:
            res = go_to(el.space, el.state, float(node.xy[0]), float(node.xy[1]), budget,
                        on_step=lambda s, _a: self._record(el, s))  # fmt: skip
            el.state, el.used = res.state, el.used + res.steps
            el.statuses.append(res.status)
        else:
            el.statuses.append("budget")
        if not node.visited:  # the node is where the agent actually got to
            node.xy, node.floor, node.visited = el.state.xy, el.state.floor, True
        el.current = node_id
        el.trajectory.append([node_id, el.state.heading, 0.0])

    def _view_of(self, heading: float) -> int:
        k = math.floor(heading % (2 * math.pi) / geo.HEADING_INCREMENT + 0.5) % geo.NUM_HEADINGS
        return k if self.num_views == 12 else k + geo.NUM_HEADINGS  # the horizon row of the 36 views

    def _candidates(self, el: _Element, panorama: np.ndarray) -> list[Candidate]:
        state, space = el.state, el.space
        here = space.position(state)
        out: list[Candidate] = []
        seen: set[str] = {el.current}
        for k, wp in enumerate(self.predictor.predict(space, state.floor, state.xy, panorama)):
            xy = np.array([wp.x, wp.y])
            node_id = self._merge(el, xy, wp.floor)
            if node_id is None:
                node_id = f"wp_{el.t}_{k}"
                el.nodes[node_id] = _Node(xy, wp.floor)
            if node_id in seen:
                continue
            seen.add(node_id)
            el.link(el.current, node_id)
            node = el.nodes[node_id]
            pos = np.array([node.xy[0], node.xy[1], space.floor_z[node.floor] + space.camera_height])
            heading, elevation = geo.heading_elevation(pos - here)
            out.append(Candidate(node_id, self._view_of(float(heading)), float(geo.wrap_angle(heading - state.heading)),
                                 float(elevation), float(np.linalg.norm(pos - here)), pos))  # fmt: skip
        return out

    def _merge(self, el: _Element, xy: np.ndarray, floor: int) -> str | None:
        best, best_d = None, self.merge_radius
        for node_id, node in el.nodes.items():
            if node.floor != floor:
                continue
            d = float(np.hypot(*(node.xy - xy)))
            if d < best_d:
                best, best_d = node_id, d
        return best

    def _panorama(self, el: _Element) -> np.ndarray:
        """(36, D) view features the agent sees: the stored panorama of the nearest viewpoint in line of sight."""
        vp = el.space.vp_ids[el.space.nearest_viewpoint(el.state.floor, el.state.xy)]
        return self.views[el.episode.scan, vp]

    def _observe(self, el: _Element) -> Observation:
        state, space = el.state, el.space
        panorama = feats = self._panorama(el)
        if self.num_views == 12 and len(feats) != geo.NUM_HEADINGS:
            feats = feats[geo.NUM_HEADINGS : 2 * geo.NUM_HEADINGS]
            rel = geo.wrap_angle(geo.VIEW_HEADINGS[: geo.NUM_HEADINGS] - state.heading)
            angles = geo.angle_feature(rel, np.zeros_like(rel), self.angle_feat_size)
        else:
            angles = geo.view_angle_features(state.heading, 0.0, self.angle_feat_size)
        return Observation(
            scan=el.episode.scan,
            viewpoint=el.current,
            heading=state.heading,
            elevation=0.0,
            position=space.position(state),
            view_feats=feats,
            view_angles=angles,
            candidates=self._candidates(el, panorama),
        )


def add_positions(env: ContinuousNavEnv, entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Put each element's low-level path (``positions``, Habitat coordinates) into its submission entry, in place."""
    by_id = {ep.instr_id: b for b, ep in enumerate(env.episodes)}
    for entry in entries:
        b = by_id.get(entry["instr_id"])
        if b is None:
            raise KeyError(f"submission entry {entry['instr_id']!r} is not an episode of the last batch")
        entry["positions"] = [list(p) for p in env.positions[b]]
    return entries
