"""The continuous world behind a generated data root: house geometry per scan, rebuilt from ``world.json``.

Real MP3D/Habitat scans are not available here, so the continuous environment exists for the procedural world
only: ``samenav.world.build.rebuild_house`` regenerates a scan's house (walls, doors, stairs, viewpoints) from the
manifest's config and seed. Coordinates of R2R-CE episodes are Habitat's (y up, -z forward, floor level); MatterSim
(x, y, z) = Habitat (x, -z, y).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from samenav.sim.continuous.geodesic import GeodesicGrid
from samenav.sim.continuous.space import AgentState, HouseSpace

__all__ = [
    "ContinuousWorld",
    "continuous_available",
    "from_habitat",
    "to_habitat",
]

MANIFEST = "world.json"


def continuous_available(root: str | Path, files: Iterable[str | Path] | None = None) -> bool:
    """Whether ``root`` is a generated world (its house geometry can be rebuilt), i.e. a continuous task can be
    evaluated; with ``files`` (a task's annotation files), also whether the world holds any of them: a world
    generated before ObjectNav-CE existed has none of its files (regenerate it to get them)."""
    if not (Path(root) / MANIFEST).is_file():
        return False
    return files is None or any(Path(f).exists() for f in files)


def from_habitat(p: Sequence[float]) -> np.ndarray:
    """Habitat (x, y_up, z) -> MatterSim (x, y, z_up)."""
    x, y, z = (float(v) for v in p)
    return np.array([x, -z, y])


def to_habitat(p: Sequence[float]) -> list[float]:
    """MatterSim (x, y, z_up) -> Habitat (x, y_up, z)."""
    x, y, z = (float(v) for v in p)
    return [round(x, 4), round(z, 4), round(-y, 4)]


class ContinuousWorld:
    """Scan -> ``HouseSpace`` (and its ``GeodesicGrid``), built lazily, kept in bounded LRU caches (a house with its
    rasters costs a few MB, a grid with its cached distance fields up to ~20 MB; annotation files list episodes house
    by house, so a few houses at a time suffice).

    Args:
        root: a generated world (``samenav.world.generate``).
        graphs: optional scan -> NavGraph; each rebuilt house's viewpoint ids are checked against it, so a data root
            whose connectivity no longer matches its manifest fails loudly instead of scoring nonsense.
        agent_radius, grid_cell: see ``HouseSpace`` and ``GeodesicGrid``.
    """

    MAX_SPACES = 16
    MAX_GRIDS = 6

    def __init__(
        self,
        root: str | Path,
        graphs: Mapping[str, Any] | None = None,
        *,
        agent_radius: float = 0.1,
        grid_cell: float = 0.1,
    ) -> None:
        self.root: Path | None = Path(root)
        if not continuous_available(self.root):
            raise FileNotFoundError(
                f"{self.root / MANIFEST}: not found; the continuous environment needs a generated world (its house "
                "geometry is rebuilt from the manifest), real MP3D scans would need Habitat"
            )
        self.graphs = graphs
        self.agent_radius = agent_radius
        self.grid_cell = grid_cell
        self._spaces: OrderedDict[str, HouseSpace] = OrderedDict()
        self._grids: OrderedDict[str, GeodesicGrid] = OrderedDict()

    @classmethod
    def from_spaces(cls, spaces: Sequence[HouseSpace], *, grid_cell: float = 0.1) -> ContinuousWorld:
        """An in-memory world of ready-made house spaces (tests, hand-made geometry); nothing is rebuilt."""
        world = cls.__new__(cls)
        world.root, world.graphs, world.grid_cell = None, None, grid_cell
        world.agent_radius = spaces[0].agent_radius if spaces else 0.1
        world._spaces = OrderedDict((s.scan, s) for s in spaces)
        world._grids = OrderedDict()
        return world

    def space(self, scan: str) -> HouseSpace:
        space = self._spaces.get(scan)
        if space is not None:
            self._spaces.move_to_end(scan)
        else:
            if self.root is None:
                raise KeyError(f"scan {scan!r} is not in this in-memory world ({', '.join(self._spaces)})")
            from samenav.world.build import rebuild_house

            house = rebuild_house(self.root, scan)
            if self.graphs is not None and scan in self.graphs:
                graph = self.graphs[scan]
                if list(graph.viewpoints) != list(house.vp_ids):
                    raise ValueError(
                        f"scan {scan}: the house rebuilt from {self.root / MANIFEST} has other viewpoints than its "
                        "connectivity file (the data root was changed after generation?)"
                    )
            space = self._spaces[scan] = HouseSpace(house, agent_radius=self.agent_radius)
            if len(self._spaces) > self.MAX_SPACES and self.root is not None:  # in-memory worlds keep theirs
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
