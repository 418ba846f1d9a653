"""ObjectNav in continuous space (Habitat ``ObjectNav-v1`` datasets: ``{split}/{split}.json.gz`` + ``content/``).

habitat-lab's ``ObjectNavDatasetV1`` layout: the split file holds the category maps and, in some releases, the
episodes themselves; ``content/{scene}.json.gz`` files hold a scene's ``episodes`` and ``goals_by_category``
(``{scene}.glb_{category}`` -> one goal per instance, each with ``view_points``: ``agent_state.position`` /
``rotation`` where the instance is visible). A file without ``goals_by_category`` carries the goals inside each
episode (habitat-lab's ``dedup_goals`` input); both are read. An episode's goals are its category's instances in its
scene; a category with no instance there is an error naming the episode, never an episode that cannot succeed.

Episode fields: ``instr_id`` = ``{scan}_{episode_id}`` (as the graph ObjectNav reader), instruction = the category
(``chest_of_drawers`` -> "chest of drawers"), heading from ``start_rotation`` (``r2r_ce.habitat_heading``), and in
``extra`` the continuous geometry in Habitat coordinates: ``start_position``, ``start_rotation``,
``object_category``, ``objects`` (the goal instances: ``object_id``, ``position``) and ``view_points`` (a
read-only (V, 3) array of every instance's view point positions, shared by the episodes of a category). With
connectivity, ``start_vp`` and ``goal_vps`` are the viewpoints nearest to the start and to each instance, and
``path`` the graph's shortest path between them (graph fields for reports and the data check; scoring uses the
view points).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from samenav.data.episode import Episode
from samenav.data.readers._base import DICT, FLOAT, ID, STR, Context, Record, load_json, nearest_goal_path
from samenav.data.readers.objnav import scan_of_scene
from samenav.data.readers.r2r_ce import _floor_points, _snap, _vec
from samenav.sim.coords import habitat_heading
from samenav.sim.graph import NavGraph

__all__ = ["goals_key", "read_objnav_ce"]


def goals_key(scene_id: str, category: str) -> str:
    """habitat-lab's ``ObjectGoalNavEpisode.goals_key``: ``{basename(scene_id)}_{category}``."""
    return f"{Path(scene_id).name}_{category}"


def _files(path: Path) -> list[Path]:
    if not path.is_file():
        raise FileNotFoundError(f"ObjectNav-CE split file not found: {path} (expected a Habitat ObjectNav-v1 "
                                "{split}.json.gz, with its scenes under content/)")  # fmt: skip
    content = path.parent / "content"
    scenes = sorted(content.glob("*.json.gz")) + sorted(content.glob("*.json")) if content.is_dir() else []
    return [path, *scenes]


def _view_points(goals_rec: list[Record], key: str, rec: Record) -> np.ndarray:
    pts = []
    for g in goals_rec:
        views = g.items("view_points")
        if not views:
            g.fail("view_points", "a non-empty list of view points (where the instance is visible)", [])
        for v in views:
            pts.append(_vec(v.sub("agent_state"), "position", 3))
    arr = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    arr.setflags(write=False)
    return arr


def read_objnav_ce(path: Path, ctx: Context, connectivity: Path) -> list[Episode]:
    ctx.scan_key = "scene_id"
    episodes: list[Episode] = []
    floors: dict[str, Any] = {}
    for file in _files(Path(path)) if ctx.limit is None else _files(Path(path))[:3]:
        data = load_json(file)
        if not isinstance(data, Mapping) or not isinstance(data.get("episodes"), list):
            raise ValueError(f"{file}: expected a Habitat ObjectNav dataset object with an 'episodes' list")
        top = Record(data, file, "dataset")
        by_key: Mapping[str, Any] = top.get("goals_by_category", DICT, {}) if "goals_by_category" in data else {}
        cache: dict[str, tuple[tuple[dict[str, Any], ...], np.ndarray]] = {}
        raw_eps = data["episodes"] if ctx.limit is None else data["episodes"][: ctx.limit]
        for i, raw in enumerate(raw_eps):
            rec = Record(raw, file, f"episodes[{i}]")
            episode_id = rec.rid = rec.get("episode_id", ID)
            scene_id = rec.get("scene_id", STR)
            scan = scan_of_scene(scene_id)
            start = _vec(rec, "start_position", 3)
            rotation = _vec(rec, "start_rotation", 4)
            own = rec.items("goals") if "goals" in rec else []
            category = rec.get("object_category", STR, None)
            if category is None and own:  # dedup_goals input: the category is the first goal's
                category = own[0].get("object_category", STR)
            if category is None:
                rec.fail("object_category", "an object category", None)
            key = goals_key(scene_id, category)
            if key not in cache:
                if own:
                    goal_recs = own
                elif key in by_key and isinstance(by_key[key], list) and by_key[key]:
                    goal_recs = Record(dict(by_key), file, "goals_by_category").items(key)
                else:
                    rec.fail("object_category", f"a category with an instance in scene {scan} (goals_by_category key "
                             f"{key!r} with at least one goal)", category)  # fmt: skip
                goals = tuple({"object_id": g.get("object_id", ID), "position": tuple(_vec(g, "position", 3))}
                              for g in goal_recs)  # fmt: skip
                cache[key] = (goals, _view_points(goal_recs, key, rec))
            goals, view_points = cache[key]
            text = category.replace("_", " ")
            extra = {"start_position": tuple(start), "start_rotation": tuple(rotation), "object_category": category,
                     "objects": goals, "view_points": view_points}  # fmt: skip
            fields = dict(heading=habitat_heading(rotation), instruction=text, instr_encoding=ctx.encode(text),
                          path_id=episode_id, target=category,
                          distance=rec.sub("info", {}).get("geodesic_distance", FLOAT, None), extra=extra)  # fmt: skip
            ctx.check_vps(rec, scan, "scene_id", ())
            if scan not in floors:
                conn = connectivity / f"{scan}_connectivity.json"
                graph = ctx.graphs[scan] if ctx.graphs is not None else NavGraph.from_json(conn) if conn.is_file() \
                    else None  # fmt: skip
                floors[scan] = None if graph is None else (graph, _floor_points(graph))
            instr_id = f"{scan}_{episode_id}"
            if floors[scan] is None or not floors[scan][1][0]:
                episodes.append(Episode(task=ctx.task, instr_id=instr_id, scan=scan, start_vp="", **fields))
                continue
            graph, points = floors[scan]
            start_vp = _snap(points, start)
            goal_vps = list(dict.fromkeys(_snap(points, list(g["position"])) for g in goals))
            path = nearest_goal_path(graph, start_vp, goal_vps) or [start_vp]
            episodes.append(ctx.episode(rec, instr_id=instr_id, scan=scan, path=path, start_vp=start_vp,
                                        goal_vps=goal_vps, path_key="start_position", goal_key="object_category",
                                        **fields))  # fmt: skip
    return episodes

