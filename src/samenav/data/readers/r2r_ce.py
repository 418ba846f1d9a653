"""R2R-CE (VLN-CE ``R2R_CE/{split}/{split}.json.gz``): R2R instructions in the continuous Habitat environment.

Episodes live in continuous space, so their exact geometry is kept in ``extra`` for the continuous env
(``start_position``, ``start_rotation`` (quaternion x, y, z, w), ``goals``, ``reference_path``, Habitat
coordinates: y up, -z forward). ``scan`` is the scene id without folder and extension, as VLN-CE does
(``mp3d/{scan}/{scan}.glb``). The VLN-CE ``instruction_tokens`` index VLN-CE's own vocabulary, so the text is
tokenised here (first 200 tokens, like R2R).

To also give the episode graph fields, positions are snapped to the nearest viewpoint of the scan's graph (``graphs``,
else the data root's connectivity file): Habitat (x, y, z) is MP3D (x, -z, y), and a viewpoint's floor point is its
camera position minus its camera ``height``. ``start_vp`` / ``path`` / ``goal_vps`` stay empty when there is no
connectivity for the scan.
The heading converts the Habitat yaw (counter-clockwise about +y, 0 facing -z) to MatterSim's (clockwise, 0 facing
+y): ``heading = -2 * atan2(q_y, q_w)`` wrapped to [0, 2 pi).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, FLOATS, ID, STR, Context, Record, list_of, load_json
from samenav.data.readers.objnav import scan_of_scene
from samenav.sim.coords import habitat_heading
from samenav.sim.graph import NavGraph


def _floor_points(graph: Any) -> tuple[tuple[str, ...], np.ndarray]:
    """Viewpoint ids and floor points (camera position minus camera height) of a ``NavGraph``."""
    floor = np.asarray(graph.positions, dtype=np.float64).copy()
    heights = getattr(graph, "heights", None)  # part of sim.graph.NavGraph; a graph without it snaps by camera
    if heights is not None:
        floor[:, 2] -= np.asarray(heights, dtype=np.float64)
    return tuple(graph.viewpoints), floor


def _snap(points: tuple[tuple[str, ...], np.ndarray], habitat_xyz: list[float]) -> str:
    ids, floor = points
    x, y, z = habitat_xyz
    d = np.linalg.norm(floor - np.array([x, -z, y]), axis=1)
    return ids[int(np.argmin(d))]


def _vec(rec: Record, key: str, n: int) -> list[float]:
    v = rec.get(key, FLOATS)
    if len(v) != n:
        rec.fail(key, f"{n} numbers", f"{len(v)} numbers")
    return v


def read_r2r_ce(path: Path, ctx: Context, connectivity: Path) -> list[Episode]:
    data = load_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise ValueError(f"{path}: expected a VLN-CE dataset object with an 'episodes' list")
    ctx.scan_key = "scene_id"
    episodes = []
    floors: dict[str, tuple[tuple[str, ...], np.ndarray] | None] = {}
    for i, raw in enumerate(data["episodes"]):
        rec = Record(raw, path, f"episodes[{i}]")
        episode_id = rec.rid = rec.get("episode_id", ID)
        scan = scan_of_scene(rec.get("scene_id", STR))
        start = _vec(rec, "start_position", 3)
        rotation = _vec(rec, "start_rotation", 4)
        text = rec.sub("instruction").get("instruction_text", STR)
        goals = [g.data for g in rec.items("goals")] if "goals" in rec else []
        goal_positions = [_vec(g, "position", 3) for g in rec.items("goals")] if goals else []
        ref = rec.get("reference_path", list_of(FLOATS), [])
        for k, p in enumerate(ref):
            if len(p) != 3:
                rec.fail(f"reference_path[{k}]", "3 numbers", f"{len(p)} numbers")
        info = rec.sub("info", {})
        distance = info.get("geodesic_distance", FLOAT, None)
        extra = {
            "start_position": tuple(start),
            "start_rotation": tuple(rotation),
            "goals": tuple(goals),
            "reference_path": tuple(tuple(p) for p in ref),
        }
        fields = dict(
            heading=habitat_heading(rotation),
            instruction=text,
            instr_encoding=ctx.encode(text),
            path_id=rec.get("trajectory_id", ID, ""),
            distance=distance,
            extra=extra,
        )
        ctx.check_vps(rec, scan, "scene_id", ())  # the scan itself must exist
        if scan not in floors:
            file = connectivity / f"{scan}_connectivity.json"
            graph = ctx.graphs[scan] if ctx.graphs is not None else NavGraph.from_json(file) if file.is_file() else None
            floors[scan] = None if graph is None else _floor_points(graph)
        points = floors[scan]
        if points is None or not points[0]:
            episodes.append(Episode(task=ctx.task, instr_id=episode_id, scan=scan, start_vp="", **fields))
            continue
        start_vp = _snap(points, start)
        vps = [start_vp]
        for p in ref:
            vp = _snap(points, p)
            if vp != vps[-1]:
                vps.append(vp)
        goal_vps = list(dict.fromkeys(_snap(points, p) for p in goal_positions)) or None
        episodes.append(
            ctx.episode(
                rec,
                instr_id=episode_id,
                scan=scan,
                path=vps,
                start_vp=start_vp,
                goal_vps=goal_vps,
                path_key="reference_path",
                goal_key="goals",
                **fields,
            )
        )
    return episodes
