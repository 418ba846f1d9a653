"""Annotation files: JSON lists, JSON lines, gzipped VLN-CE datasets, BBoxes.json; compact and deterministic."""

from __future__ import annotations

import gzip
import json
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any


def _dump(obj: Any) -> str:
    return json.dumps(obj, ensure_ascii=False, separators=(",", ":"))


def write_json(path: Path, obj: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_dump(obj), encoding="utf-8")
    return path


def write_jsonl(path: Path, records: Iterable[Any]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(_dump(r) + "\n" for r in records), encoding="utf-8")
    return path


def write_json_gz(path: Path, obj: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(_dump(obj).encode("utf-8"), compresslevel=6, mtime=0))
    return path


_WORD = re.compile(r"[a-z0-9']+|[^\sa-z0-9']")


def vlnce_words(text: str) -> list[str]:
    return _WORD.findall(text.lower())


def vlnce_vocab(texts: Iterable[str]) -> dict[str, Any]:
    """VLN-CE's ``instruction_vocab``: sorted word list after the pad and unknown tokens."""
    words = sorted({w for t in texts for w in vlnce_words(t)})
    word_list = ["<PAD>", "<UNK>", *words]
    return {"word_list": word_list, "word2idx_dict": {w: i for i, w in enumerate(word_list)},
            "num_vocab": len(word_list), "UNK_INDEX": 1, "PAD_INDEX": 0}  # fmt: skip


def write_vlnce(path: Path, episodes: Sequence[dict[str, Any]], vocab: Mapping[str, Any]) -> Path:
    """``{split}.json.gz``: the episodes with ``instruction_tokens`` indexing ``vocab``."""
    index = vocab["word2idx_dict"]
    for ep in episodes:
        ins = ep["instruction"]
        ins["instruction_tokens"] = [index.get(w, 1) for w in vlnce_words(ins["instruction_text"])]
    return write_json_gz(path, {"episodes": list(episodes), "instruction_vocab": dict(vocab)})


# ----------------------------------------------------------------------------------------------- per-layout formats


def same_rxr_records(records: Iterable[Mapping[str, Any]], encode: Callable[[str], list[int]]) -> list[dict[str, Any]]:
    """RxR guide records in the SAME release's ``RXR-EN_{split}_enc.json`` shape: English guides only, one
    instruction a record in R2R's lists, BERT ids pre-encoded (SAME keeps up to 512)."""
    out = []
    for r in records:
        if not str(r["language"]).startswith("en"):
            continue
        out.append({"path_id": r["path_id"], "instruction_id": r["instruction_id"], "scan": r["scan"],
                    "path": r["path"], "heading": r["heading"], "language": r["language"],
                    "instructions": [r["instruction"]], "instr_encodings": [encode(r["instruction"])]})  # fmt: skip
    return out


def r2r_shaped_augmentation(records: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """ScaleVLN augmentation lines (``instr_id``, ``instr_encoding``) as ScaleVLN's R2R-shaped ``.json`` file: one
    record per path with ``instructions`` / ``instr_encodings`` and the ids in ``instr_ids``."""
    out = []
    for r in records:
        path_id = str(r["instr_id"]).rsplit("_", 1)[0]
        out.append({"path_id": path_id, "scan": r["scan"], "path": r["path"], "heading": r["heading"],
                    "instructions": [r["instruction"]], "instr_encodings": [r["instr_encoding"]],
                    "instr_ids": [r["instr_id"]]})  # fmt: skip
    return out


def write_task_file(
    path: Path,
    file_format: str,
    records: Sequence[dict[str, Any]],
    *,
    encode: Callable[[str], list[int]],
    ce_vocab: Mapping[str, Any],
) -> int:
    """Write one task's split in its format (``TaskSpec.file_format``; RxR and the augmentation come in two shapes,
    chosen by the layout path's suffix, see ``samenav.data.readers``); returns the number of records written."""
    if file_format == "json":
        write_json(path, records)
    elif file_format == "jsonl":
        write_jsonl(path, records)
    elif file_format == "rxr":
        if path.suffix == ".json":
            records = same_rxr_records(records, encode)
            write_json(path, records)
        else:
            write_jsonl(path, records)
    elif file_format == "augmentation":
        if path.suffix == ".json":
            write_json(path, r2r_shaped_augmentation(records))
        else:
            write_jsonl(path, records)
    elif file_format == "vlnce":
        write_vlnce(path, records, ce_vocab)
    else:  # "scenes" folders are written scene by scene (samenav.world.build)
        raise ValueError(f"no annotation writer for file format {file_format!r}")
    return len(records)
