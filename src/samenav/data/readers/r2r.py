"""R2R (``R2R_{split}_enc.json``) and every file in its shape (PREVALENT / ScaleVLN ``.json`` augmentation).

One record holds a path and three instructions; DUET splits it into one episode per instruction with
``instr_id = f"{path_id}_{j}"`` and cuts the pre-encoded ids as ``instr_encodings[j][:max_instr_len]``
(VLN-DUET ``map_nav_src/r2r/data_utils.py``, ``construct_instrs``); so do we.
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, ID, INTS, STR, STRS, Context, Record, list_of, records


def r2r_episode_fields(rec: Record) -> tuple[str, str, list[str], float]:
    """The fields every R2R-shaped record shares: scan, path_id, path, heading."""
    rec.rid = path_id = rec.get("path_id", ID)
    scan = rec.get("scan", STR)
    path = rec.get("path", STRS)
    heading = rec.get("heading", FLOAT)
    return scan, path_id, path, heading


def r2r_instructions(rec: Record) -> list[tuple[str, list[int]]]:
    """``(text, ids)`` per instruction; both lists must line up."""
    texts = rec.get("instructions", STRS)
    encodings = rec.get("instr_encodings", list_of(INTS))
    if len(encodings) != len(texts):
        rec.fail("instr_encodings", f"one encoding per instruction ({len(texts)})", f"{len(encodings)} encodings")
    return list(zip(texts, encodings))


def read_r2r(path: Path, ctx: Context) -> list[Episode]:
    episodes = []
    for rec in records(path, jsonl=False, limit=ctx.limit):
        scan, path_id, vps, heading = r2r_episode_fields(rec)
        distance = rec.get("distance", FLOAT, None)
        # Augmentation files in this shape carry their own ids (ScaleVLN ``instr_ids``); official files derive them.
        instrs = r2r_instructions(rec)
        ids = rec.get("instr_ids", list_of(ID), None) or [f"{path_id}_{j}" for j in range(len(instrs))]
        if len(ids) != len(instrs):
            rec.fail("instr_ids", f"one id per instruction ({len(instrs)})", f"{len(ids)} ids")
        for instr_id, (text, enc) in zip(ids, instrs):
            episodes.append(
                ctx.episode(
                    rec,
                    instr_id=instr_id,
                    scan=scan,
                    path=vps,
                    heading=heading,
                    instruction=text,
                    instr_encoding=ctx.cut(enc),
                    path_id=path_id,
                    distance=distance,
                )
            )
    return episodes
