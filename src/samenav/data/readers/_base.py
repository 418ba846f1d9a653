"""What every reader shares: file loading, typed field access with precise errors, viewpoint validation.

A user pointing ``data.root`` at a half-downloaded or mis-named folder should learn from one message which
file, which record and which field is wrong and what was expected, so all readers go through ``Record``
instead of indexing dicts directly.
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NoReturn

from samenav.data.episode import Episode
from samenav.data.tokenizer import BertTokenizer, default_tokenizer

_MISSING: Any = object()


@dataclass(frozen=True)
class Kind:
    """A field type: a readable name for messages and a converter that returns None on mismatch."""

    name: str
    convert: Callable[[Any], Any]
    item: Kind | None = None  # element kind of a list kind, to point at the first bad element


def _scalar(*types: type) -> Callable[[Any], Any]:
    def convert(v: Any) -> Any:
        return v if isinstance(v, types) and not isinstance(v, bool) else None

    return convert


def _float(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _ident(v: Any) -> str | None:
    # Ids are ints in some files (R2R path_id) and strings in others (ScaleVLN instr_id); episodes keep strings.
    return str(v) if isinstance(v, str | int) and not isinstance(v, bool) else None


def list_of(kind: Kind) -> Kind:
    def convert(v: Any) -> list | None:
        if not isinstance(v, list):
            return None
        out = [kind.convert(x) for x in v]
        return None if any(x is None for x in out) else out

    return Kind(f"list of {kind.name}", convert, kind)


STR = Kind("string", _scalar(str))
INT = Kind("integer", _scalar(int))
FLOAT = Kind("number", _float)
BOOL = Kind("boolean", lambda v: v if isinstance(v, bool) else None)
ID = Kind("id (string or integer)", _ident)
DICT = Kind("object", lambda v: v if isinstance(v, dict) else None)
LIST = Kind("list", lambda v: v if isinstance(v, list) else None)
STRS = list_of(STR)
INTS = list_of(INT)
FLOATS = list_of(FLOAT)
DICTS = list_of(DICT)


def _describe(v: Any) -> str:
    if isinstance(v, list):
        return f"a list of {len(v)}" if v else "an empty list"
    if isinstance(v, dict):
        return "an object"
    text = json.dumps(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _first_bad(kind: Kind, value: Any, name: str) -> tuple[str, Kind, Any]:
    """The innermost element that breaks ``kind`` (``path[3]``), so a message points at it."""
    if kind.item is not None and isinstance(value, list):
        for i, v in enumerate(value):
            if kind.item.convert(v) is None:
                return _first_bad(kind.item, v, f"{name}[{i}]")
    return name, kind, value


class Record:
    """One annotation record (or a nested object inside one) and where it came from."""

    def __init__(self, data: Any, file: Path, index: int | str, prefix: str = "", rid: str | None = None) -> None:
        self.file = file
        self.index = index
        self.prefix = prefix
        self.rid = rid
        if not isinstance(data, dict):
            self.fail(None, "a JSON object", data)
        self.data: dict[str, Any] = data

    def where(self, key: str | None = None) -> str:
        loc = f"{self.file}: record {self.index}"
        if self.rid is not None:
            loc += f" (id {self.rid})"
        name = f"{self.prefix}{key}" if key is not None else self.prefix.rstrip(".")
        return f"{loc}, field '{name}'" if name else loc

    def fail(self, key: str | None, expected: str, got: Any = _MISSING) -> NoReturn:
        what = "missing" if got is _MISSING else f"got {_describe(got)}"
        raise ValueError(f"{self.where(key)}: expected {expected}, {what}")

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, kind: Kind, default: Any = _MISSING) -> Any:
        """The field converted to ``kind``; ``default`` when absent (or null) if one is given, else an error."""
        value = self.data.get(key, _MISSING)
        if value is _MISSING or (value is None and default is not _MISSING):
            if default is not _MISSING:
                return default
            self.fail(key, kind.name)
        out = kind.convert(value)
        if out is None:
            name, bad_kind, bad = _first_bad(kind, value, key)
            self.fail(name, bad_kind.name, bad)
        return out

    def sub(self, key: str, default: Any = _MISSING) -> Record:
        """A nested object, with messages that name its full path (``start_pano.pano``)."""
        value = self.get(key, DICT, default)
        return Record(value, self.file, self.index, f"{self.prefix}{key}.", self.rid)

    def items(self, key: str, kind: Kind = DICT) -> list[Record]:
        """A list of nested objects, each named ``key[i]`` in messages."""
        return [
            Record(v, self.file, self.index, f"{self.prefix}{key}[{i}].", self.rid)
            for i, v in enumerate(self.get(key, list_of(kind)))
        ]


# ----------------------------------------------------------------------------------------------- files


def _open_text(path: Path) -> str:
    if not path.is_file():
        raise FileNotFoundError(f"annotation file not found: {path}")
    raw = path.read_bytes()
    if path.suffix == ".gz":
        try:
            raw = gzip.decompress(raw)
        except OSError as e:
            raise ValueError(f"{path}: not a gzip file ({e})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not UTF-8 text ({e})") from None


def load_json(path: Path) -> Any:
    """One JSON document (optionally gzipped)."""
    text = _open_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        hint = " (it looks like JSON lines; this reader expects one JSON document)" if "Extra data" in e.msg else ""
        raise ValueError(f"{path}: not valid JSON at line {e.lineno} column {e.colno}: {e.msg}{hint}") from None


def load_json_list(path: Path) -> list[Any]:
    data = load_json(path)
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a JSON list of records, got a JSON {type(data).__name__}")
    return data


def load_jsonl(path: Path, limit: int | None = None) -> list[tuple[int, Any]]:
    """``(line number, object)`` per non-empty line (the first ``limit`` ones), so errors can name the line."""
    out: list[tuple[int, Any]] = []
    for n, line in enumerate(_open_text(path).splitlines(), start=1):
        if limit is not None and len(out) >= limit:
            break
        if not line.strip():
            continue
        try:
            out.append((n, json.loads(line)))
        except json.JSONDecodeError as e:
            raise ValueError(
                f"{path}: line {n} is not a JSON object ({e.msg}); this reader expects JSON lines, one record a line"
            ) from None
    return out


def load_json_list_head(path: Path, limit: int) -> list[Any]:
    """The first ``limit`` elements of a JSON list, parsed one by one: a data check reads a multi-GB augmentation
    file's first records without parsing the rest (which is not validated)."""
    text = _open_text(path)
    decoder = json.JSONDecoder()
    i = len(text) - len(text.lstrip())
    if not text[i : i + 1] == "[":
        raise ValueError(f"{path}: expected a JSON list of records, it does not start with '['")
    out: list[Any] = []
    i += 1
    while len(out) < limit:
        while i < len(text) and text[i] in " \t\r\n,":
            i += 1
        if i >= len(text) or text[i] == "]":
            break
        try:
            obj, i = decoder.raw_decode(text, i)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: record {len(out)} is not valid JSON at line {e.lineno} column {e.colno}: "
                             f"{e.msg}") from None  # fmt: skip
        out.append(obj)
    return out


def records(path: Path, jsonl: bool, limit: int | None = None) -> list[Record]:
    """The file's records, each a ``Record`` indexed by list position (JSON) or line number (JSON lines); with
    ``limit``, only the first ``limit`` records are read (a cheap format check)."""
    if jsonl:
        lines = load_jsonl(path) if limit is None else load_jsonl(path, limit)
        return [Record(obj, path, f"at line {n}") for n, obj in lines]
    data = load_json_list(path) if limit is None else load_json_list_head(path, limit)
    return [Record(obj, path, i) for i, obj in enumerate(data)]


# ----------------------------------------------------------------------------------------------- episodes


@dataclass
class Context:
    """What a reader needs besides its file: graphs to validate against, the tokenizer, the token budget."""

    task: str
    split: str
    graphs: Mapping[str, Any] | None
    max_tokens: int
    _tokenizer: BertTokenizer | None = None
    scan_key: str = "scan"  # the field the scan id comes from, for messages (``scene_id`` in Habitat files)
    limit: int | None = None  # read only the first records of each file (``samenav.data.check``)

    @property
    def tokenizer(self) -> BertTokenizer:
        if self._tokenizer is None:
            self._tokenizer = default_tokenizer()
        return self._tokenizer

    def encode(self, text: str, truncation: Literal["right", "left"] = "right") -> tuple[int, ...]:
        return tuple(self.tokenizer.encode(text, self.max_tokens, truncation=truncation))

    def cut(self, ids: Sequence[int]) -> tuple[int, ...]:
        """Pre-encoded ids cut as DUET does (``ids[:max_instr_len]``): a longer sequence loses its [SEP]."""
        return tuple(ids[: self.max_tokens])

    def check_vps(self, rec: Record, scan: str, key: str, vps: Iterable[str]) -> None:
        """Every viewpoint must exist in the scan's connectivity: a typo'd id is an error, never a skip."""
        if self.graphs is None:
            return
        if scan not in self.graphs:
            raise ValueError(f"{rec.where(self.scan_key)}: scan {scan!r} has no connectivity graph")
        index = self.graphs[scan].index
        for vp in vps:
            if vp not in index:
                raise ValueError(f"{rec.where(key)}: viewpoint {vp!r} is not in the connectivity of scan {scan!r}")

    def require_graph(self, rec: Record, scan: str, why: str) -> Any:
        if self.graphs is None:
            raise ValueError(f"{rec.where()}: {why} needs the navigation graphs; pass graphs= to read_episodes")
        self.check_vps(rec, scan, self.scan_key, ())
        return self.graphs[scan]

    def episode(
        self,
        rec: Record,
        *,
        instr_id: str,
        scan: str,
        path: Sequence[str],
        start_vp: str | None = None,
        goal_vps: Sequence[str] | None = None,
        path_key: str = "path",
        goal_key: str = "path",
        **fields: Any,
    ) -> Episode:
        """An Episode after validating its viewpoints.

        A path that is only the start and comes without goals (what test splits hold) means "no reference": the
        episode gets ``path=()`` and no goals. Otherwise the goal defaults to the path's end.
        """
        if start_vp is None and not path:
            rec.fail(path_key, "a non-empty path", [])
        start = start_vp if start_vp is not None else path[0]
        ref = tuple(path) if len(path) > 1 or goal_vps else ()
        goals = tuple(goal_vps) if goal_vps is not None else (ref[-1:] if ref else ())
        self.check_vps(rec, scan, path_key, [start, *path])
        self.check_vps(rec, scan, goal_key, goals)
        return Episode(task=self.task, instr_id=instr_id, scan=scan, start_vp=start, path=ref, goal_vps=goals, **fields)


def nearest_goal_path(graph: Any, start: str, goals: Iterable[str]) -> list[str] | None:
    """Shortest path from ``start`` to the closest reachable goal (ties -> first listed); None if none is reachable."""
    best: tuple[float, str] | None = None
    for goal in goals:
        if goal not in graph.index:
            continue
        d = float(graph.distance(start, goal))
        if math.isfinite(d) and (best is None or d < best[0]):
            best = (d, goal)
    return None if best is None else list(graph.shortest_path(start, best[1]))
