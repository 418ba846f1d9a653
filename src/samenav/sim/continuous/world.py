"""The continuous world behind a data root: house geometry per scan, from whoever can build it.

Real MP3D/Habitat scans are not available here, so the continuous environment exists for the procedural world
only, whose houses (walls, doors, stairs, viewpoints) its generator rebuilds from the manifest's config and seed.
That is the world's business, one layer up, so this class takes the rebuilding as a callable ``houses(scan)``:
``samenav.world.source.continuous_world(root, graphs)`` builds one for a generated world. Coordinates of R2R-CE
episodes are Habitat's (y up, -z forward, floor level; ``samenav.sim.coords``).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from samenav.sim.continuous.geodesic import GeodesicGrid
from samenav.sim.continuous.space import AgentState, HouseSpace
from samenav.sim.coords import from_habitat

if TYPE_CHECKING:
    from samenav.world.house import House

__all__ = ["ContinuousWorld"]


class ContinuousWorld:
    """Scan -> ``HouseSpace`` (and its ``GeodesicGrid``), built lazily, kept in bounded LRU caches (a house with its
    rasters costs a few MB, a grid with its cached distance fields up to ~20 MB; annotation files list episodes house
    by house, so a few houses at a time suffice).

    Args:
        root: the data root the houses belong to (named in messages).
        graphs: optional scan -> NavGraph; each rebuilt house's viewpoint ids are checked against it, so a data root
            whose connectivity no longer matches its manifest fails loudly instead of scoring nonsense.
        houses: ``houses(scan) -> House``, the house behind a scan (the world's ``rebuild_house`` for a generated
            world; ``samenav.world.source.continuous_world`` passes it).
        agent_radius, grid_cell: see ``HouseSpace`` and ``GeodesicGrid``.
    """

    MAX_SPACES = 16
    MAX_GRIDS = 6

    def __init__(
        self,
        root: str | Path,
        graphs: Mapping[str, Any] | None = None,
        *,
        houses: Callable[[str], House],
        agent_radius: float = 0.1,
        grid_cell: float = 0.1,
    ) -> None:
        self.root: Path | None = Path(root)
        self.houses: Callable[[str], House] | None = houses
        self.graphs = graphs
        self.agent_radius = agent_radius
        self.grid_cell = grid_cell
        self._spaces: OrderedDict[str, HouseSpace] = OrderedDict()
        self._grids: OrderedDict[str, GeodesicGrid] = OrderedDict()

    @classmethod
    def from_spaces(cls, spaces: Sequence[HouseSpace], *, grid_cell: float = 0.1) -> ContinuousWorld:
        """An in-memory world of ready-made house spaces (tests, hand-made geometry); nothing is rebuilt."""
        world = cls.__new__(cls)
        world.root, world.houses, world.graphs, world.grid_cell = None, None, None, grid_cell
        world.agent_radius = spaces[0].agent_radius if spaces else 0.1
        world._spaces = OrderedDict((s.scan, s) for s in spaces)
        world._grids = OrderedDict()
        return world

    def space(self, scan: str) -> HouseSpace:
        space = self._spaces.get(scan)
        if space is not None:
            self._spaces.move_to_end(scan)
        else:
            if self.houses is None:
                raise KeyError(f"scan {scan!r} is not in this in-memory world ({', '.join(self._spaces)})")
            house = self.houses(scan)
            if self.graphs is not None and scan in self.graphs:
                graph = self.graphs[scan]
                if list(graph.viewpoints) != list(house.vp_ids):
                    raise ValueError(
                        f"scan {scan}: the house rebuilt for {self.root} has other viewpoints than its "
                        "connectivity file (the data root was changed after generation?)"
                    )
            space = self._spaces[scan] = HouseSpace(house, agent_radius=self.agent_radius)
            if len(self._spaces) > self.MAX_SPACES and self.houses is not None:  # in-memory worlds keep theirs
                self._spaces.popitem(last=False)
        return space

    def grid(self, scan: str) -> GeodesicGrid:
        grid = self._grids.get(scan)
        if grid is not None:
            self._grids.move_to_end(scan)
        else:
            grid = self._grids[scan] = GeodesicGrid(self.space(scan), cell=self.grid_cell, cache_size=32)
            if len(self._grids) > self.MAX_GRIDS:
                self._grids.popitem(last=False)
        return grid

    def floor_point(self, scan: str, habitat: Sequence[float]) -> tuple[float, float, int]:
        """(x, y, floor) of a Habitat floor position."""
        p = from_habitat(habitat)
        return float(p[0]), float(p[1]), self.space(scan).floor_of_z(float(p[2]))

    def viewpoint_point(self, scan: str, vp: str) -> tuple[float, float, int]:
        """(x, y, floor) under a viewpoint (stair-flight viewpoints count on the lower floor)."""
        space = self.space(scan)
        try:
            v = space.vp_ids.index(vp)
        except ValueError:
            raise KeyError(f"viewpoint {vp!r} is not in scan {scan}") from None
        return float(space.vp_xy[v, 0]), float(space.vp_xy[v, 1]), int(space.vp_floor[v])

    def start_state(self, episode: Any) -> AgentState:
        """The pose an episode starts in: R2R-CE's ``extra['start_position']``, else (graph episodes, e.g. ObjectNav
        run in continuous space) under its start viewpoint; heading ``episode.heading``."""
        extra = episode.extra or {}
        if "start_position" in extra:
            x, y, floor = self.floor_point(episode.scan, extra["start_position"])
        elif episode.start_vp:
            x, y, floor = self.viewpoint_point(episode.scan, episode.start_vp)
        else:
            raise KeyError(f"episode {episode.instr_id}: no 'start_position' in extra and no start viewpoint")
        return AgentState(x, y, floor, float(episode.heading) % (2 * np.pi))

    def goal_points(self, episode: Any) -> list[tuple[float, float, int]]:
        """R2R-CE ``extra['goals']`` positions, else the goal viewpoints (any of them counts, as ObjectNav's)."""
        goals = (episode.extra or {}).get("goals") or ()
        if goals:
            return [self.floor_point(episode.scan, g["position"]) for g in goals]
        if episode.goal_vps:
            return [self.viewpoint_point(episode.scan, vp) for vp in episode.goal_vps]
        raise ValueError(f"episode {episode.instr_id}: no goals to score against (a test split?)")

    def reference_points(self, episode: Any) -> list[tuple[float, float, int]]:
        """R2R-CE ``extra['reference_path']``, else the points under the reference path's viewpoints."""
        ref = (episode.extra or {}).get("reference_path") or ()
        if ref:
            return [self.floor_point(episode.scan, p) for p in ref]
        if episode.path:
            return [self.viewpoint_point(episode.scan, vp) for vp in episode.path]
        raise ValueError(f"episode {episode.instr_id}: no reference path to score against (a test split?)")

    def view_points(self, episode: Any) -> tuple[np.ndarray, np.ndarray]:
        """(V, 2) floor points and (V,) floors of an ObjectNav-CE episode's goal view points (``extra['view_points']``,
        Habitat floor positions from where a goal instance is visible)."""
        pts = np.asarray((episode.extra or {}).get("view_points", ()), dtype=np.float64).reshape(-1, 3)
        if not len(pts):
            raise ValueError(f"episode {episode.instr_id}: no goal view points to score against")
        space = self.space(episode.scan)
        floors = {float(y): space.floor_of_z(float(y)) for y in np.unique(pts[:, 1])}
        return np.stack([pts[:, 0], -pts[:, 2]], 1), np.array([floors[float(y)] for y in pts[:, 1]], dtype=np.int64)
