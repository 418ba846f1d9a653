"""RxR-EN (``rxr_{split}_guide.jsonl``): long instructions on paths that are not shortest paths.

RxR ships raw text (its ``_enc_xlmr`` files hold XLM-R ids, useless for a BERT text encoder), so the English
guide instructions (``language`` ``en-IN`` / ``en-US``) are tokenised here, keeping the first 250 tokens.
``instr_id`` is the RxR ``instruction_id`` as a string, the key RxR submissions use (VLN-HAMT's
``finetune_src/r2r/data_utils.py`` prefixes ``path_id``; the SAME release does the same with its own prefix).
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, ID, STR, STRS, Context, records


def read_rxr(path: Path, ctx: Context) -> list[Episode]:
    episodes = []
    for rec in records(path, jsonl=True):
        instr_id = rec.rid = rec.get("instruction_id", ID)
        language = rec.get("language", STR)
        if not language.startswith("en"):
            continue  # RxR-EN: the Hindi and Telugu guides are a different task
        text = rec.get("instruction", STR)
        extra = {"language": language, "annotator_id": rec.get("annotator_id", ID, None)}
        if "edit_distance" in rec:
            extra["edit_distance"] = rec.get("edit_distance", FLOAT)
        episodes.append(
            ctx.episode(
                rec,
                instr_id=instr_id,
                scan=rec.get("scan", STR),
                path=rec.get("path", STRS),
                heading=rec.get("heading", FLOAT),
                instruction=text,
                instr_encoding=ctx.encode(text),
                path_id=rec.get("path_id", ID, ""),
                extra=extra,
            )
        )
    return episodes
