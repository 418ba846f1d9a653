"""ObjectNav in continuous space (``objnav_ce``): Habitat ObjectNav-v1 episodes for the procedural houses.

Layout (habitat-lab's ``ObjectNavDatasetV1``): ``ObjectNav_CE/{split}/{split}.json.gz`` holds the category maps
(``category_to_task_category_id``, ``category_to_mp3d_category_id``) and no episodes; ``content/{scan}.json.gz``
holds a scene's ``episodes`` (``episode_id``, ``scene_id``, ``start_position``, ``start_rotation``,
``object_category``, ``goals: []``, ``info``) and its ``goals_by_category``, keyed ``{scan}.glb_{category}``: one
goal per instance (``object_id``, ``object_name``, ``object_category``, ``position``, ``room_id``, ``room_name``,
``view_points``). Coordinates are Habitat's (y up, -z forward, floor level).

View points (``ObjectViewLocation``): the free points of a 0.1 m grid within 1.0 m of the instance's footprint (a
disc of its width) on its floor that keep the agent radius from walls and see its centre; each faces the object.
Habitat's ObjectNav success (stop within 0.1 m of a view point) then means: stop within about 1 m of an instance,
in sight of it, as Habitat's view points do. ``iou`` is null: the world renders no images to measure it on.

Starts: a free point within 0.5 m of a random viewpoint whose geodesic distance to the nearest view point of the
category is 2 .. 25 m (``info.geodesic_distance``, the free-space grid of ``sim.continuous.geodesic``). Episodes
per house and split: ObjectNav's count (``episodes.objnav``), drawn from this task's own random stream, so
generating them changes no byte of any other file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from samenav.world.catalog import OBJNAV_CATEGORIES, room_name
from samenav.world.episodes.common import SPLIT_CODES, HouseContext, random_heading
from samenav.world.writers.annotations import write_json_gz

__all__ = ["GRID", "VIEW_RADIUS", "category_maps", "objnav_ce_generator", "objnav_ce_scene", "view_points",
           "write_objnav_ce"]

GRID = 0.1  # metres between view points: any point of the region is within 0.071 m of one (< the 0.1 m success)
VIEW_RADIUS = 1.0  # metres from the instance's footprint (Habitat: view points within 1 m of the object)
START_GEODESIC = (2.0, 25.0)  # metres to the nearest view point
START_JITTER = 0.5


def view_points(space: Any, obj: Any, agent_radius: float) -> np.ndarray:
    """(V, 2) floor points from which ``obj`` is a goal (see the module docstring), on its floor."""
    cx, cy = float(obj.position[0]), float(obj.position[1])
    r0 = float(obj.width) / 2
    reach = r0 + VIEW_RADIUS
    xs = np.arange(math.floor((cx - reach) / GRID), math.ceil((cx + reach) / GRID) + 1) * GRID
    ys = np.arange(math.floor((cy - reach) / GRID), math.ceil((cy + reach) / GRID) + 1) * GRID
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], 1).round(4)
    d = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
    pts = pts[(d >= r0) & (d <= reach)]
    if not len(pts):
        return pts
    pts = pts[space.clearance(obj.floor, pts) >= agent_radius + 1e-6]
    if not len(pts):
        return pts
    return pts[space.line_of_sight(obj.floor, pts, np.repeat([[cx, cy]], len(pts), 0))]


def _habitat(x: float, y: float, z: float) -> list[float]:
    from samenav.sim.coords import to_habitat

    return to_habitat((x, y, z))


def objnav_ce_scene(ctx: HouseContext, count: int, split: str, next_id: int, stream: int) -> dict[str, Any] | None:
    """One scene's content file (``episodes`` + ``goals_by_category``), or None when nothing can be asked here;
    ``stream`` is the task's random-stream id (``TaskSpec.world_code``)."""
    from samenav.sim.continuous.geodesic import GeodesicGrid
    from samenav.sim.continuous.space import HouseSpace
    from samenav.sim.coords import habitat_rotation

    if count <= 0:
        return None
    house = ctx.house
    space = HouseSpace(house)
    scan = house.scan
    cats = sorted({o.category for o in house.objects if o.category in OBJNAV_CATEGORIES})
    if not cats:
        return None
    goals: dict[str, list[dict[str, Any]]] = {}  # only the categories episodes ask for, as Habitat's dedup_goals
    points: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # category -> (xy, floors) of all its view points

    def category_goals(category: str) -> tuple[np.ndarray, np.ndarray]:
        if category in points:
            return points[category]
        entries, xys, fls = [], [np.zeros((0, 2))], [np.zeros(0, dtype=np.int64)]
        for o in house.objects:
            if o.category != category:
                continue
            vps = view_points(space, o, space.agent_radius)
            if not len(vps):
                continue
            fz = space.floor_z[o.floor]
            views = []
            for x, y in vps:
                heading = math.atan2(float(o.position[0]) - x, float(o.position[1]) - y) % (2 * math.pi)
                views.append({"agent_state": {"position": _habitat(float(x), float(y), fz),
                                              "rotation": habitat_rotation(heading)}, "iou": None})  # fmt: skip
            room = next(r for r in house.rooms if r.rid == o.room)
            entries.append({
                "object_id": int(o.oid), "object_name": f"{o.category}_{o.oid}", "object_category": o.category,
                "position": _habitat(*(float(c) for c in o.position)), "radius": None,
                "room_id": str(room.rid), "room_name": room_name(room.rtype), "view_points": views,
            })  # fmt: skip
            xys.append(vps)
            fls.append(np.full(len(vps), o.floor))
        if entries:
            goals[f"{scan}.glb_{category}"] = entries
        points[category] = (np.concatenate(xys), np.concatenate(fls))
        return points[category]

    grid = GeodesicGrid(space, cell=0.1, cache_size=len(cats) + 1)
    rng = np.random.default_rng([ctx.seed, house.index, stream, SPLIT_CODES[split], 0])
    episodes: list[dict[str, Any]] = []
    for _ in range(count * 4):
        if len(episodes) >= count:
            break
        category = cats[int(rng.integers(len(cats)))]
        v = int(rng.integers(house.num_viewpoints))
        floor = int(space.vp_floor[v])
        r, h = START_JITTER * math.sqrt(float(rng.random())), 2 * math.pi * float(rng.random())
        sx = float(space.vp_xy[v, 0]) + r * math.sin(h)
        sy = float(space.vp_xy[v, 1]) + r * math.cos(h)
        heading = random_heading(rng)
        if space.clearance(floor, np.array([[sx, sy]]))[0] < 0.2:
            continue
        xy, fl = category_goals(category)
        if not len(xy):
            continue  # no instance of it can be seen from free space
        dist = float(grid.distances_to_set(np.array([[sx, sy]]), np.array([floor]), xy, fl)[0])
        if not START_GEODESIC[0] <= dist <= START_GEODESIC[1]:
            continue
        near = int(np.argmin(np.where(fl == floor, np.hypot(xy[:, 0] - sx, xy[:, 1] - sy), np.inf)))
        fz = space.floor_z[floor]
        episodes.append({
            "episode_id": str(next_id + len(episodes)), "scene_id": f"mp3d/{scan}/{scan}.glb",
            "start_position": _habitat(round(sx, 4), round(sy, 4), fz), "start_rotation": habitat_rotation(heading),
            "object_category": category, "goals": [],
            "info": {"geodesic_distance": round(dist, 4),
                     "euclidean_distance": round(float(np.hypot(xy[near, 0] - sx, xy[near, 1] - sy)), 4)
                     if fl[near] == floor else None},
        })  # fmt: skip
    if not episodes:
        return None
    asked = {f"{scan}.glb_{e['object_category']}" for e in episodes}
    return {"episodes": episodes, "goals_by_category": {k: v for k, v in sorted(goals.items()) if k in asked}}


def category_maps() -> dict[str, dict[str, int]]:
    """``category_to_task_category_id`` and ``category_to_mp3d_category_id`` (the same ids here)."""
    ids = {c: i for i, c in enumerate(OBJNAV_CATEGORIES)}
    return {"category_to_task_category_id": ids, "category_to_mp3d_category_id": dict(ids)}


def write_objnav_ce(path: Path, scenes: dict[str, dict[str, Any]]) -> int:
    """``{split}.json.gz`` (category maps, no episodes) and ``content/{scan}.json.gz`` per scene; returns the count."""
    write_json_gz(path, {**category_maps(), "episodes": []})
    for scan, content in sorted(scenes.items()):
        write_json_gz(path.parent / "content" / f"{scan}.json.gz", content)
    return sum(len(c["episodes"]) for c in scenes.values())


def objnav_ce_generator(req: Any) -> list[dict[str, Any]]:
    """``TaskSpec.world`` of ``objnav_ce`` (a ``samenav.world.build.EpisodeRequest``): the house's scene content as
    a one-element list ([] for none), with as many episodes as ObjectNav has in this house and split (its scene
    file: the goal table, then the episodes), so the presets need no count of their own."""
    from samenav.tasks import get_task

    objnav = list(req.house.get("objnav") or [])
    scene = objnav_ce_scene(req.ctx, max(0, len(objnav) - 1), req.split, 0, int(get_task("objnav_ce").world_code))
    return [scene] if scene else []
