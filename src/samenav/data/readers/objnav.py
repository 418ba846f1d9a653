"""ObjectNav on the MP3D graph (Habitat-Web demonstrations mapped to viewpoints), one JSON per scene.

Format of the SAME release (``src/tasks/datasets/objnav_mp3d.py``): each ``ObjectNav/annotations/{split}/*.json``
is a JSON list whose first element maps ``goals_key`` -> list of goal entries (the last one's
``all_observation_viewpoint_ids`` are the viewpoints from which an instance is visible) and whose other elements
are episodes: ``episode_id``, ``scene_id`` (``mp3d/{scan}/{scan}.glb``), ``goals_key``, ``path`` (the
demonstration on the graph), optionally ``object_category``, ``heading`` (SAME uses 0), ``instruction`` /
``instr_encoding``. The instruction is the goal category alone (``goals_key`` is ``{scene}.glb_{category}``
when ``object_category`` is absent).

Training demonstrations (splits without "val" in the name, as in SAME) longer than 25 viewpoints are replaced by
the shortest path to the nearest goal viewpoint (this needs ``graphs``; SAME takes the first goal whose path has
3-14 viewpoints instead). The original demonstration stays in ``extra["demo_path"]``.
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, ID, INTS, STR, STRS, Context, Record, load_json_list, nearest_goal_path

MAX_DEMO_LEN = 25


def scan_of_scene(scene_id: str) -> str:
    """``mp3d/{scan}/{scan}.glb`` (or an HM3D ``.basis.glb``) -> ``{scan}``."""
    return Path(scene_id).name.split(".")[0]


def _category_of(goals_key: str) -> str:
    """``{scene}.glb_{category}`` -> ``{category}`` (categories contain '_': ``chest_of_drawers``)."""
    _, sep, category = goals_key.partition(".glb_")
    return category if sep else goals_key


def _goal_viewpoints(objects: Record, goals_key: str, rec: Record) -> list[str]:
    if goals_key not in objects:
        rec.fail("goals_key", f"a key of the scene's goal table (element 0 of {objects.file.name})", goals_key)
    entries = objects.items(goals_key)
    if not entries:
        objects.fail(goals_key, "a non-empty list of goal entries", [])
    return entries[-1].get("all_observation_viewpoint_ids", STRS)


def read_objnav(folder: Path, ctx: Context) -> list[Episode]:
    if not folder.is_dir():
        raise FileNotFoundError(f"ObjectNav annotation folder not found: {folder} (expected one JSON per scene)")
    files = sorted(p for p in folder.iterdir() if p.suffix in (".json", ".gz"))
    if not files:
        raise ValueError(f"{folder}: no scene files (*.json) in the ObjectNav annotation folder")
    refine = "val" not in ctx.split
    ctx.scan_key = "scene_id"
    episodes = []
    for file in files if ctx.limit is None else files[:2]:  # a format check reads two scenes
        data = load_json_list(file)
        if not data:
            raise ValueError(f"{file}: empty; expected [goal table, episode, ...]")
        objects = Record(data[0], file, 0)
        for i, raw in enumerate(data[1:] if ctx.limit is None else data[1 : 1 + ctx.limit], start=1):
            rec = Record(raw, file, i)
            episode_id = rec.rid = rec.get("episode_id", ID)
            scan = scan_of_scene(rec.get("scene_id", STR))
            goals_key = rec.get("goals_key", STR)
            goals = _goal_viewpoints(objects, goals_key, rec)
            demo = rec.get("path", STRS)
            category = rec.get("object_category", STR, None) or _category_of(goals_key)
            text = rec.get("instruction", STR, None) or category.replace("_", " ")
            enc = rec.get("instr_encoding", INTS, None)
            ctx.check_vps(rec, scan, "path", demo)
            vps = demo
            if refine and len(demo) > MAX_DEMO_LEN:
                graph = ctx.require_graph(rec, scan, f"replacing a demonstration longer than {MAX_DEMO_LEN} steps")
                ctx.check_vps(rec, scan, "goals_key", goals)
                vps = nearest_goal_path(graph, demo[0], goals) or demo
            episodes.append(
                ctx.episode(
                    rec,
                    instr_id=f"{scan}_{episode_id}",
                    scan=scan,
                    path=vps,
                    goal_vps=goals,
                    goal_key="goals_key",
                    heading=rec.get("heading", FLOAT, 0.0),
                    instruction=text,
                    instr_encoding=ctx.cut(enc) if enc is not None else ctx.encode(text),
                    path_id=episode_id,
                    target=category,
                    extra={"goals_key": goals_key, "demo_path": tuple(demo)},
                )
            )
    return episodes
