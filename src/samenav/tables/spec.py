"""Table specs: one YAML file per paper table under ``experiments/specs/``.

A spec says which runs make the table (rows -> Hydra overrides on top of ``+experiment=<experiment>``), which
numbers each row reports (column groups -> ``split/task/metric`` keys of ``metrics.json``), the paper's numbers
exactly as printed, and the paper's claims as predicates. Everything else in ``samenav.tables`` reads specs only
through :func:`load_spec`, so the format is checked in one place and errors name the file and the field.

Row kinds:
    * run row: ``overrides`` (possibly empty for the experiment's reference row) — a training run per seed;
    * ``reuse: <table>/<row>``: the same configuration as another table's run row (the paper prints identical numbers,
      e.g. the SAME row of Tables 2, 3, 6 and 7) — read from that run, never trained twice;
    * ``paper_only: true``: another method's published numbers, shown for context, never run.

What a run row's weights start from is data too: the spec's ``init`` (``pretrained``: the cached checkpoint of the
profile's VLN pretraining, resolved when the sweep starts; ``none``: no VLN pretraining), which a run row may
override with its own ``init`` (Table 2's "SAME w/o pretrain"). A reused row starts where its source does.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from samenav.metrics.names import HIGHER_IS_BETTER, LOWER_IS_BETTER, NEUTRAL

# Direction of each metric key of ``metrics.json``: the metrics' own (samenav.metrics.names).
METRICS = HIGHER_IS_BETTER | LOWER_IS_BETTER | NEUTRAL
CLAIM_KINDS = ("best", "worst", "better")
INIT_MODES = ("pretrained", "none")  # a run row starts from the profile's pretrained checkpoint, or from none
_ID = re.compile(r"^[a-z0-9_]+$")


class SpecError(ValueError):
    """A malformed spec; the message names the file and the field."""


class PaperNumber(float):
    """A number from the paper that remembers how the paper printed it (``15.30``, ``67``)."""

    text: str

    def __new__(cls, value: float, text: str | None = None) -> PaperNumber:
        obj = super().__new__(cls, value)
        obj.text = text if text is not None else f"{value:g}"
        return obj


class _SpecLoader(yaml.SafeLoader):
    """SafeLoader whose numbers keep their printed text, so tables show ``15.30`` as the paper does."""


def _number(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> PaperNumber:
    text = loader.construct_scalar(node)
    return PaperNumber(float(text), str(text))


_SpecLoader.add_constructor("tag:yaml.org,2002:float", _number)
_SpecLoader.add_constructor("tag:yaml.org,2002:int", _number)


@dataclass(frozen=True)
class Column:
    """One reported number: ``key`` in ``metrics.json`` (``{task}`` is filled per row for per-task tables)."""

    key: str
    group: str
    metric: str
    task: str
    pending: str | None = None  # why the number cannot exist yet (shown as "not yet available")

    def key_for(self, row: Row) -> str:
        """The metrics key this column reads for ``row``."""
        return self.key.replace("{task}", row.task or "{task}")

    def task_for(self, row: Row) -> str:
        return self.task.replace("{task}", row.task or "{task}")


@dataclass(frozen=True)
class Group:
    """Header group of columns sharing split and task (``R2R (Val Unseen)``)."""

    label: str
    split: str
    task: str
    metrics: tuple[str, ...]
    pending: str | None = None


@dataclass(frozen=True)
class Row:
    """One table row; exactly one of run (``overrides``), ``reuse`` or ``paper_only``."""

    id: str
    label: str
    overrides: tuple[str, ...] = ()
    reuse: tuple[str, str] | None = None
    paper_only: bool = False
    reference: bool = False
    task: str | None = None
    zero_shot: frozenset[str] = frozenset()
    note: str | None = None
    paper: tuple[PaperNumber | None, ...] = ()
    init: str | None = None  # INIT_MODES: run rows and (after load_specs) reused rows; None for paper-only rows

    @property
    def runs(self) -> bool:
        """True for rows this table trains itself."""
        return not self.paper_only and self.reuse is None


@dataclass(frozen=True)
class Claim:
    """A sentence of the paper as a predicate over the table's means (see :mod:`samenav.tables.claims`)."""

    text: str
    kind: str
    row: str
    keys: tuple[str, ...]
    others: tuple[str, ...] = ()
    reduce: str = "each"
    margin: float = 0.0
    strict: bool = False  # ties fail; always true for ``better``


@dataclass(frozen=True)
class TableSpec:
    """A paper table: its runs, its columns, the paper's numbers and claims."""

    id: str
    title: str
    paper_label: str
    experiment: str | None
    groups: tuple[Group, ...]
    rows: tuple[Row, ...]
    claims: tuple[Claim, ...] = ()
    notes: tuple[str, ...] = ()
    figure_metrics: tuple[str, ...] = ()
    row_header: str = "Method"
    init: str | None = None  # what the run rows start from unless a row says otherwise (INIT_MODES)
    path: Path | None = field(default=None, compare=False)

    @property
    def columns(self) -> tuple[Column, ...]:
        return tuple(
            Column(f"{g.split}/{g.task}/{m}", g.label, m, g.task, g.pending) for g in self.groups for m in g.metrics
        )

    def row(self, row_id: str) -> Row:
        for r in self.rows:
            if r.id == row_id:
                return r
        raise KeyError(f"{self.id}: no row {row_id!r}; rows: {', '.join(r.id for r in self.rows)}")

    @property
    def reference_row(self) -> Row | None:
        return next((r for r in self.rows if r.reference), None)


def _need(d: Mapping[str, Any], key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if key not in d:
        raise SpecError(f"{where}: missing field {key!r}")
    value = d[key]
    if not isinstance(value, kind):
        raise SpecError(f"{where}.{key}: expected {kind}, got {type(value).__name__} {value!r}")
    return value


def _text(value: Any) -> str:
    return value.text if isinstance(value, PaperNumber) else str(value)


def _group(d: Mapping[str, Any], where: str) -> Group:
    metrics = tuple(_text(m) for m in _need(d, "metrics", where, list))
    bad = [m for m in metrics if m not in METRICS]
    if bad or not metrics:
        raise SpecError(f"{where}.metrics: unknown {bad or 'empty list'}; valid: {', '.join(sorted(METRICS))}")
    return Group(
        label=_text(_need(d, "label", where, (str, float))),
        split=_need(d, "split", where, str),
        task=_need(d, "task", where, str),
        metrics=metrics,
        pending=d.get("pending"),
    )


def _paper(values: Any, groups: Sequence[Group], where: str) -> tuple[PaperNumber | None, ...]:
    """Flatten one row's paper numbers (one list per column group, ``null`` where the paper prints ``-``)."""
    if values is None:
        return (None,) * sum(len(g.metrics) for g in groups)
    if not isinstance(values, list) or len(values) != len(groups):
        raise SpecError(f"{where}.paper: expected {len(groups)} lists (one per column group), got {values!r}")
    out: list[PaperNumber | None] = []
    for g, vals in zip(groups, values):
        if not isinstance(vals, list) or len(vals) != len(g.metrics):
            raise SpecError(
                f"{where}.paper[{g.label}]: expected {len(g.metrics)} numbers {list(g.metrics)}, got {vals}"
            )
        for v in vals:
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise SpecError(f"{where}.paper[{g.label}]: {v!r} is not a number or null")
            out.append(v if v is None or isinstance(v, PaperNumber) else PaperNumber(v))
    return tuple(out)


def _row(d: Mapping[str, Any], groups: Sequence[Group], where: str) -> Row:
    rid = _text(_need(d, "id", where, (str, float)))
    if not _ID.match(rid):
        raise SpecError(f"{where}.id: {rid!r} must match {_ID.pattern} (it names a run directory)")
    where = f"{where}[{rid}]"
    kinds = [k for k in ("overrides", "reuse", "paper_only") if d.get(k) is not None and d.get(k) is not False]
    if len(kinds) != 1:
        raise SpecError(f"{where}: give exactly one of overrides / reuse / paper_only, got {kinds or 'none'}")
    reuse = None
    if "reuse" in d:
        parts = str(d["reuse"]).split("/")
        if len(parts) != 2:
            raise SpecError(f"{where}.reuse: expected '<table>/<row>', got {d['reuse']!r}")
        reuse = (parts[0], parts[1])
    overrides = d.get("overrides") or []
    if not isinstance(overrides, list) or not all(isinstance(o, str) and "=" in o for o in overrides):
        raise SpecError(f"{where}.overrides: expected a list of Hydra overrides 'key=value', got {overrides!r}")
    zero_shot = d.get("zero_shot", [])
    if not isinstance(zero_shot, list):
        raise SpecError(f"{where}.zero_shot: expected a list of task names, got {zero_shot!r}")
    init = d.get("init")
    if init is not None and kinds != ["overrides"]:
        raise SpecError(f"{where}.init: only a run row says what it starts from (a reused row starts where its "
                        f"source does, a paper-only row is never run)")  # fmt: skip
    if init is not None and init not in INIT_MODES:
        raise SpecError(f"{where}.init: expected one of {', '.join(INIT_MODES)}, got {init!r}")
    return Row(
        id=rid,
        label=_text(_need(d, "label", where, (str, float))),
        overrides=tuple(overrides),
        reuse=reuse,
        paper_only=bool(d.get("paper_only", False)),
        reference=bool(d.get("reference", False)),
        task=d.get("task"),
        zero_shot=frozenset(zero_shot),
        note=d.get("note"),
        paper=_paper(d.get("paper"), groups, where),
        init=init,
    )


def _claim(d: Mapping[str, Any], spec_rows: Mapping[str, Row], keys: set[str], where: str) -> Claim:
    text = _need(d, "text", where, str)
    kinds = [k for k in CLAIM_KINDS if k in d]
    if len(kinds) != 1:
        raise SpecError(f"{where} ({text!r}): give exactly one of {', '.join(CLAIM_KINDS)}")
    kind = kinds[0]
    body = _need(d, kind, where, dict)
    where = f"{where}.{kind}"
    row = _text(_need(body, "row", where, (str, float)))
    claim_keys = body.get("keys", [body["key"]] if "key" in body else None)
    if not claim_keys:
        raise SpecError(f"{where}: give 'key' or 'keys'")
    others_field = "than" if kind == "better" else "among"
    others = body.get(others_field, [])
    others = [others] if isinstance(others, str) else list(others)
    if kind == "better" and not others:
        raise SpecError(f"{where}: 'better' needs 'than: [rows]'")
    for r in [row, *others]:
        if r not in spec_rows:
            raise SpecError(f"{where}: unknown row {r!r}; rows: {', '.join(spec_rows)}")
    directions = set()
    for k in claim_keys:
        if k not in keys:
            raise SpecError(f"{where}: key {k!r} is not a column of this table")
        metric = k.rsplit("/", 1)[-1]
        if metric in NEUTRAL:
            raise SpecError(f"{where}: {metric!r} has no better direction; claims need a ranked metric")
        directions.add(metric in HIGHER_IS_BETTER)
    reduce = body.get("reduce", "each")
    if reduce not in ("each", "mean"):
        raise SpecError(f"{where}.reduce: 'each' or 'mean', got {reduce!r}")
    if reduce == "mean" and len(directions) > 1:
        raise SpecError(f"{where}: cannot average metrics of opposite directions")
    strict = bool(body.get("strict", kind == "better"))
    return Claim(text, kind, row, tuple(claim_keys), tuple(others), reduce, float(body.get("margin", 0.0)), strict)


def parse_spec(data: Mapping[str, Any], where: str = "spec") -> TableSpec:
    """Validate a spec mapping (the parsed YAML) into a :class:`TableSpec`."""
    if not isinstance(data, Mapping):
        raise SpecError(f"{where}: expected a mapping at top level")
    groups = tuple(_group(g, f"{where}.groups[{i}]") for i, g in enumerate(_need(data, "groups", where, list)))
    if not groups:
        raise SpecError(f"{where}.groups: empty")
    rows = tuple(_row(r, groups, f"{where}.rows") for r in _need(data, "rows", where, list))
    by_id = {r.id: r for r in rows}
    if len(by_id) != len(rows):
        raise SpecError(f"{where}.rows: duplicate row ids")
    if sum(r.reference for r in rows) > 1:
        raise SpecError(f"{where}.rows: at most one reference row")
    init = data.get("init")
    if init is not None and init not in INIT_MODES:
        raise SpecError(f"{where}.init: expected one of {', '.join(INIT_MODES)}, got {init!r}")
    if init is None and any(r.runs and r.init is None for r in rows):
        raise SpecError(f"{where}: run rows need 'init' ({' | '.join(INIT_MODES)}: whether they start from the "
                        "profile's VLN-pretrained checkpoint), for the table or for each run row")  # fmt: skip
    rows = tuple(replace(r, init=r.init or init) if r.runs else r for r in rows)
    for r in rows:
        if r.init == "pretrained" and any(o.lstrip("+~").startswith("init_from=") for o in r.overrides):
            raise SpecError(f"{where}.rows[{r.id}]: 'init: pretrained' gives the row its init_from; drop the "
                            "init_from override (or make the row 'init: none')")  # fmt: skip
    per_task = any("{task}" in g.task for g in groups)
    for r in rows:
        if per_task and not r.task:
            raise SpecError(f"{where}.rows[{r.id}]: columns use {{task}}, so the row needs 'task'")
    spec = TableSpec(
        id=_need(data, "id", where, str),
        title=_need(data, "title", where, str),
        paper_label=_need(data, "paper_label", where, str),
        experiment=data.get("experiment"),
        groups=groups,
        rows=rows,
        notes=tuple(data.get("notes", [])),
        figure_metrics=tuple(data.get("figure_metrics", [])),
        row_header=str(data.get("row_header", "Method")),
        init=init,
    )
    keys = {c.key for c in spec.columns}
    claims = tuple(_claim(c, by_id, keys, f"{where}.claims[{i}]") for i, c in enumerate(data.get("claims", [])))
    if any(r.runs for r in rows) and not spec.experiment:
        raise SpecError(f"{where}: run rows need 'experiment' (the conf/experiment/ file they override)")
    return replace(spec, claims=claims)


def load_spec(path: Path) -> TableSpec:
    """Read and validate one spec file; the table id must equal the file stem."""
    path = Path(path)
    with path.open() as f:
        data = yaml.load(f, Loader=_SpecLoader)
    spec = parse_spec(data, where=str(path))
    if spec.id != path.stem:
        raise SpecError(f"{path}: id {spec.id!r} must equal the file name {path.stem!r}")
    return replace(spec, path=path)


def load_specs(specs_dir: Path) -> dict[str, TableSpec]:
    """All specs of a directory, with ``reuse`` references checked across tables."""
    specs = {p.stem: load_spec(p) for p in sorted(Path(specs_dir).glob("*.yaml"))}
    if not specs:
        raise SpecError(f"{specs_dir}: no *.yaml table specs")
    for spec in specs.values():
        for row in spec.rows:
            if row.reuse is None:
                continue
            table, rid = row.reuse
            target = specs.get(table)
            if target is None or rid not in {r.id for r in target.rows}:
                raise SpecError(f"{spec.path}: rows[{row.id}].reuse: no row {table}/{rid}")
            if not target.row(rid).runs:
                raise SpecError(f"{spec.path}: rows[{row.id}].reuse: {table}/{rid} is not a run row")
    # a reused row starts from what its source starts from
    return {sid: replace(spec, rows=tuple(replace(r, init=specs[r.reuse[0]].row(r.reuse[1]).init)
                                          if r.reuse is not None else r for r in spec.rows))
            for sid, spec in specs.items()}  # fmt: skip


def run_rows(specs: Mapping[str, TableSpec]) -> Iterator[tuple[TableSpec, Row]]:
    """Every (table, row) that trains, in spec order."""
    for spec in specs.values():
        for row in spec.rows:
            if row.runs:
                yield spec, row


def source(spec: TableSpec, row: Row) -> tuple[str, str] | None:
    """The (table, row) whose runs hold ``row``'s numbers; None for paper-only rows."""
    if row.paper_only:
        return None
    return row.reuse if row.reuse is not None else (spec.id, row.id)
