"""CVDN / NDH (``CVDN/annotations/{split}.json``): navigate from a dialog history.

The text mirrors the SAME release (``src/tasks/datasets/cvdn.py``): "The goal room contains a {target}." then
one line per turn, "Question: ..." (navigator) or "Answer: ..." (oracle), each message ending in "?" or "." (a
"." is added otherwise), lines joined by newlines. Like VLN-HAMT (``finetune_src/cvdn/main.py``, which keeps
``instr_encoding[-max_instr_len:]``) the LAST 100 tokens are kept, since the latest turns matter most; unlike
HAMT, [CLS] stays first and [SEP] last.

Reference path (SAME's "trusted_path"): ``planner_path``; where it does not end in ``end_panos`` (the planner
only shows the next few steps) it becomes the shortest path to the nearest end pano, which needs ``graphs``.
HAMT instead draws a fresh shortest path to a random end pano every batch (or the player path). Test records
have no ``end_panos``: the path is just the start.
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, ID, INT, STR, STRS, Context, Record, nearest_goal_path, records


def cvdn_instruction(rec: Record) -> str:
    """The target sentence and the dialog turns as one text."""
    lines = [f"The goal room contains a {rec.get('target', STR)}."]
    for turn in rec.items("dialog_history"):
        msg = turn.get("message", STR)
        msg = msg if msg.endswith(("?", ".")) else msg + "."
        role = turn.get("role", STR)
        if role == "navigator":
            lines.append(f"Question: {msg}")
        elif role == "oracle":
            lines.append(f"Answer: {msg}")
        else:
            turn.fail("role", "'navigator' or 'oracle'", role)
    return "\n".join(lines)


def read_cvdn(path: Path, ctx: Context) -> list[Episode]:
    episodes = []
    for rec in records(path, jsonl=False, limit=ctx.limit):
        inst_idx = rec.rid = rec.get("inst_idx", ID)
        scan = rec.get("scan", STR)
        start_pano = rec.sub("start_pano")
        start = start_pano.get("pano", STR)
        heading = start_pano.get("heading", FLOAT)
        text = cvdn_instruction(rec)
        nav_history = rec.get("nav_history", STRS, [])
        end_panos = rec.get("end_panos", STRS, None)
        planner = rec.get("planner_path", STRS, None)
        player = rec.get("player_path", STRS, None)
        vps = planner if planner else [start]
        if planner and planner[0] != start:
            rec.fail("planner_path", f"a path starting at start_pano.pano {start!r}", planner[0])
        if end_panos is not None and not end_panos:
            rec.fail("end_panos", "at least one end viewpoint", end_panos)
        if end_panos and vps[-1] not in end_panos:
            ctx.check_vps(rec, scan, "end_panos", end_panos)
            graph = ctx.require_graph(rec, scan, "extending planner_path to the nearest end pano")
            vps = nearest_goal_path(graph, start, end_panos) or rec.fail("end_panos", "an end pano reachable by path")
        ctx.check_vps(rec, scan, "nav_history", nav_history)
        extra = {
            "end_panos": tuple(end_panos or ()),
            "nav_history": tuple(nav_history),
            "dialog_history": tuple(t.data for t in rec.items("dialog_history")),
            "planner_path": tuple(planner or ()),
            "player_path": tuple(player or ()),
            "start_elevation": start_pano.get("elevation", FLOAT, 0.0),
        }
        if "game_idx" in rec:
            extra["game_idx"] = rec.get("game_idx", INT)
        episodes.append(
            ctx.episode(
                rec,
                instr_id=inst_idx,
                scan=scan,
                path=vps,
                start_vp=start,
                goal_vps=end_panos,
                path_key="planner_path",
                goal_key="end_panos",
                heading=heading,
                instruction=text,
                instr_encoding=ctx.encode(text, truncation="left"),
                path_id=inst_idx,
                target=rec.get("target", STR),
                extra=extra,
            )
        )
    return episodes
