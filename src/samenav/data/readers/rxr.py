"""RxR-EN: long instructions on paths that are not shortest paths, in the three shapes releases ship.

- JSON lines, one instruction a line (``instruction_id``, ``path_id``, ``scan``, ``path``, ``heading``,
  ``instruction``, ``language``): the RxR release's ``rxr_{split}_guide.jsonl`` and VLN-HAMT's pre-encoded
  ``rxr_{split}_guide_enc_xlmr.jsonl`` (``finetune_src/r2r/data_utils.py``), which adds ``instr_encoding``. Those
  ids are XLM-R's, useless to a BERT text encoder, so the text is tokenised here (first 250 tokens) and the field is
  never read. ``instr_id`` is ``instruction_id`` as a string, the key RxR's leaderboard uses; only the English
  guides (``language`` ``en-*``) are RxR-EN. Files cut down to one language by later code drop the field and say
  the language in their name instead (``rxr_{split}_guide_enc_xlmr_en.jsonl``, HAMT-era scripts keep the English
  guides so): a record without ``language`` takes the tag its file name carries (a ``_``/``.``-separated part
  ``en``, ``en-US``, ``en-IN``, ``hi``, ``te``, ...); with neither, the record is refused naming both.
- A JSON list in R2R's shape: the SAME release's ``RXR-EN_{split}_enc.json`` (``src/tasks/datasets/rxr.py``), BERT
  ids pre-encoded, either ``instructions`` / ``instr_encodings`` lists or one ``instruction`` / ``instr_encoding``.
  The ids are cut to 250 as DUET cuts (``ids[:max_len]``). ``instr_id`` is what SAME writes in its result files,
  ``{path_id}_{k}`` with k the record's ``instrucion_id`` (sic, SAME's spelling) or else the instruction's index.

Every episode keeps the RxR ``instruction_id`` (None where a SAME record has none) in ``extra``, so a submission
keyed ``{path_id}_{instruction_id}`` (VLN-HAMT / DUET result files) or by ``instruction_id`` alone can be matched
(``samenav.metrics.evaluate.match_rxr_ids``).
"""

from __future__ import annotations

from pathlib import Path

from samenav.data.episode import Episode
from samenav.data.readers._base import FLOAT, ID, INTS, STR, STRS, Context, Record, list_of, records

# RxR's guide languages, as tags and as the bare codes file names use
LANGUAGES = ("en-US", "en-IN", "hi-IN", "te-IN", "en", "hi", "te")


def _english(rec: Record, default: str | None = None) -> tuple[bool, str | None]:
    language = rec.get("language", STR, None) or default
    return (language is None or language.startswith("en")), language


def file_language(path: Path) -> str | None:
    """The language a file's name says it holds (``rxr_val_seen_guide_enc_xlmr_en.jsonl`` -> ``en``), or None."""
    parts = path.name.replace(".", "_").split("_")
    named = [p for p in parts if p in LANGUAGES]
    return named[-1] if named else None


def read_rxr(path: Path, ctx: Context) -> list[Episode]:
    if path.suffix == ".json":
        return _read_same(path, ctx)
    episodes = []
    named = file_language(path)
    for rec in records(path, jsonl=True, limit=ctx.limit):
        instr_id = rec.rid = rec.get("instruction_id", ID)
        english, language = _english(rec, named)
        if language is None:
            rec.fail("language", "a language tag (en-US, en-IN, hi-IN, te-IN), or a file name that names the one "
                     "language it holds (rxr_{split}_guide_enc_xlmr_en.jsonl)")
        if not english:
            continue  # RxR-EN: the Hindi and Telugu guides are a different task
        text = rec.get("instruction", STR)
        extra = {"language": language, "annotator_id": rec.get("annotator_id", ID, None), "instruction_id": instr_id}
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


def _read_same(path: Path, ctx: Context) -> list[Episode]:
    episodes = []
    for rec in records(path, jsonl=False, limit=ctx.limit):
        rec.rid = path_id = rec.get("path_id", ID)
        english, language = _english(rec)
        if not english:
            continue
        if "instructions" in rec:
            texts = rec.get("instructions", STRS)
            encodings = rec.get("instr_encodings", list_of(INTS))
            if len(encodings) != len(texts):
                rec.fail("instr_encodings", f"one encoding per instruction ({len(texts)})", f"{len(encodings)}")
        else:
            texts, encodings = [rec.get("instruction", STR)], [rec.get("instr_encoding", INTS)]
        same_key = rec.get("instrucion_id", ID, None)
        rxr_id = rec.get("instruction_id", ID, None)
        scan, vps, heading = rec.get("scan", STR), rec.get("path", STRS), rec.get("heading", FLOAT)
        for j, (text, enc) in enumerate(zip(texts, encodings)):
            episodes.append(
                ctx.episode(
                    rec,
                    instr_id=f"{path_id}_{same_key if same_key is not None else j}",
                    scan=scan,
                    path=vps,
                    heading=heading,
                    instruction=text,
                    instr_encoding=ctx.cut(enc),
                    path_id=path_id,
                    extra={"language": language, "instruction_id": rxr_id if len(texts) == 1 else None},
                )
            )
    return episodes
