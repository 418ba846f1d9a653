"""Annotation files: JSON lists, JSON lines, gzipped VLN-CE datasets, BBoxes.json; compact and deterministic."""

from __future__ import annotations

import gzip
import json
import re
from collections.abc import Iterable, Mapping, Sequence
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
