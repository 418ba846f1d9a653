"""SOON (``{split}_enc_pseudo_obj_label.jsonl``): find an object from a long target description.

Mirrors VLN-DUET ``map_nav_src/soon/data_utils.py`` / ``soon/env.py``: one episode per entry of ``instructions``
(each a dict of parts; the ``full`` one is used), ``instr_id = f"{path_id}_{j}"``, ids cut to 100 tokens; the goal
viewpoints are the bboxes' ``image_id``s and the object label at a goal viewpoint is its ``pseudo_label.obj_id``.
SOON files carry no heading: DUET evaluates from heading 1.52 rad (and draws a random one in training), so an
absent heading reads as 1.52.
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import DICT, FLOAT, ID, INTS, STR, STRS, Context, records

SOON_EVAL_HEADING = 1.52


def read_soon(path: Path, ctx: Context) -> list[Episode]:
    episodes = []
    for rec in records(path, jsonl=True, limit=ctx.limit):
        path_id = rec.rid = rec.get("path_id", ID)
        scan = rec.get("scan", STR)
        vps = rec.get("path", STRS)
        heading = rec.get("heading", FLOAT, SOON_EVAL_HEADING)
        bboxes: dict[str, dict] = {}
        labels: dict[str, str | None] = {}
        names: dict[str, str] = {}
        for box in rec.items("bboxes") if "bboxes" in rec else []:  # test splits have no targets
            vp = box.get("image_id", STR)
            box.sub("target").sub("center")  # the polygon detection success is scored against must be there
            bboxes[vp] = box.data
            has_label = box.data.get("pseudo_label") is not None
            labels[vp] = box.sub("pseudo_label").get("obj_id", ID) if has_label else None
            names[vp] = box.get("obj_name", STR, "")
        if not bboxes and len(vps) > 1:
            rec.fail("bboxes", "at least one target bbox")
        # The episode's object is the one labelled at the reference end (other goal viewpoints keep theirs in extra).
        end = vps[-1] if vps and vps[-1] in bboxes else next(iter(bboxes), "")
        texts = [part.get("full", STR) for part in rec.items("instructions", DICT)]
        encs = [part.get("full", INTS) for part in rec.items("instr_encodings", DICT)]
        if len(encs) != len(texts):
            rec.fail("instr_encodings", f"one encoding per instruction ({len(texts)})", f"{len(encs)} encodings")
        for j, (text, enc) in enumerate(zip(texts, encs)):
            episodes.append(
                ctx.episode(
                    rec,
                    instr_id=f"{path_id}_{j}",
                    scan=scan,
                    path=vps,
                    goal_vps=list(bboxes) if bboxes else None,
                    goal_key="bboxes",
                    heading=heading,
                    instruction=text,
                    instr_encoding=ctx.cut(enc),
                    path_id=path_id,
                    obj_id=labels.get(end),
                    target=names.get(end) or None,
                    extra={"bboxes": bboxes, "obj_labels": labels},
                )
            )
    return episodes
