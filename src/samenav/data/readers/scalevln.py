"""Augmentation data (ScaleVLN, PREVALENT): many generated instruction-path pairs, used as the ScaleVLN task.

JSON-lines files (``scalevln_{split}_enc.jsonl``) hold one instruction per line: ``instr_id, scan, path,
heading`` (0 when absent, as the SAME release reads it), ``instr_encoding`` and optionally ``instruction``; the
REVERIE-style ones add ``pos_vps``, the viewpoints that see the target, which become the goal. JSON files are in
the R2R shape (``instructions`` / ``instr_encodings``, ScaleVLN adds ``instr_ids``) and read as R2R.
Files without text get the decoded token ids as their instruction.
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, ID, INTS, STR, STRS, Context, records
from samenav.data.readers.r2r import read_r2r


def read_scalevln(path: Path, ctx: Context) -> list[Episode]:
    if path.suffix == ".json":
        return read_r2r(path, ctx)
    episodes = []
    for rec in records(path, jsonl=True, limit=ctx.limit):
        instr_id = rec.rid = rec.get("instr_id", ID)
        enc = ctx.cut(rec.get("instr_encoding", INTS))
        text = rec.get("instruction", STR, None)
        pos_vps = rec.get("pos_vps", STRS, None)
        episodes.append(
            ctx.episode(
                rec,
                instr_id=instr_id,
                scan=rec.get("scan", STR),
                path=rec.get("path", STRS),
                goal_vps=pos_vps or None,
                goal_key="pos_vps",
                heading=rec.get("heading", FLOAT, 0.0),
                instruction=text if text is not None else ctx.tokenizer.decode(enc),
                instr_encoding=enc,
                path_id=rec.get("path_id", ID, ""),
            )
        )
    return episodes
