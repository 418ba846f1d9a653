"""Render a collected table as Markdown, LaTeX and JSON: ours (mean ± std over seeds) beside the paper's number.

Every cell reads ``ours (paper)``. ``ours`` is a number only when a finished run wrote it; otherwise it says why
there is none: ``–`` (no finished run; the row's status says failed or not run), ``n/a`` (the run wrote no such
metric), ``not yet available`` (the capability does not exist yet). Zero-shot cells (tasks the row did not train on)
are italic in Markdown and LaTeX and flagged in JSON. A cell based on fewer seeds than its row shows its own
``[n=...]``.

Each claim of the paper gets a verdict with an interval (:mod:`samenav.tables.stats`): holds, contradicted or
undecided, the gap with its 95 % interval, the method, and for an undecided claim roughly how many seeds would decide
it; the paper's own numbers are judged too, as a check of the transcription.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from samenav.metrics.names import metric_name
from samenav.report.progress import format_duration
from samenav.tables.claims import ClaimResult
from samenav.tables.collect import Cell, RowResult, TableResult
from samenav.tables.spec import Column
from samenav.tables.stats import Verdict

_STATUS = {"done": "done", "partial": "partial", "failed": "FAILED", "missing": "not run", "paper": "paper only"}
_VERDICT = {True: "✓ holds", False: "✗ does not hold", None: "? undetermined"}
_MARK = {"holds": "✓", "contradicted": "✗"}
_LATEX_ESCAPES = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                  "~": r"\textasciitilde{}", "^": r"\^{}", "\\": r"\textbackslash{}", "±": r"$\pm$",
                  "λ": r"$\lambda$", "↑": r"$\uparrow$", "↓": r"$\downarrow$", "✓": r"\checkmark{}",
                  "✗": r"$\times$", "–": "--"}  # fmt: skip


def _decimals(table: TableResult, col_index: int) -> int:
    """Decimals for our numbers in a column: as many as the paper prints there, at least one (means over seeds)."""
    printed = [
        len(c.paper.text.split(".")[1]) if "." in c.paper.text else 0
        for rr in table.rows
        if (c := rr.cells[col_index]).paper is not None
    ]
    return max([1, *printed])


def ours_text(cell: Cell, decimals: int) -> str:
    """Our side of a cell: ``52.1 ± 1.2``, or the reason there is no number."""
    if cell.status == "ok":
        assert cell.mean is not None
        text = f"{cell.mean:.{decimals}f}"
        return text if cell.std is None else f"{text} ± {cell.std:.{decimals}f}"
    return {"pending": "not yet available", "absent": "n/a"}.get(cell.status, "–")


def verdict_how(v: Verdict) -> str:
    """Method, seeds and (for an undecided claim) the seeds that would decide it, in words."""
    parts = [] if v.method == "none" else [v.method, f"{v.n_seeds} seed(s) per row at least"]
    if v.seeds_to_decide is not None:
        parts.append(f"~{v.seeds_to_decide} seeds per row would decide it at this variance")
    if v.note:
        parts.append(v.note)
    return "; ".join(parts)


def verdict_text(v: Verdict) -> str:
    mark = _MARK.get(v.verdict, "?")
    return f"{mark} {v.verdict}"


def gap_text(v: Verdict) -> str:
    if v.gap is None:
        return "–"
    if v.interval is None:
        return f"{v.gap:+.2f} (no interval)"
    return f"{v.gap:+.2f} [{v.interval[0]:+.2f}, {v.interval[1]:+.2f}]"


def paper_text(cell: Cell) -> str:
    return "-" if cell.paper is None else cell.paper.text


def _seeds(rr: RowResult) -> str:
    if rr.status == "paper":
        return ""
    done = ",".join(map(str, rr.seeds_done)) or "none"
    return done if rr.status == "done" else f"{done} of {len(rr.runs)}"


def _n(rr: RowResult) -> str:
    return "" if rr.status == "paper" else str(len(rr.seeds_done))


def _cell_text(c: Cell, decimals: int, row_n: int) -> str:
    own_n = f" [n={c.n}]" if c.status == "ok" and c.n != row_n else ""
    return f"{ours_text(c, decimals)}{own_n} ({paper_text(c)})"


def _versions(table: TableResult) -> list[str]:
    """The code version(s) the finished runs ran (several only with allow_mixed_versions=true)."""
    if len(table.versions) <= 1:
        return [f"code version of the runs: `{v}`" for v in table.versions]
    listed = "; ".join(f"`{v}`: {', '.join(runs)}" for v, runs in table.versions.items())
    return [f"**mixed code versions** (allow_mixed_versions=true): {listed}"]


def _source(rr: RowResult, table: TableResult) -> str:
    if rr.source is None or rr.source == (table.spec.id, rr.row.id):
        return ""
    return f" (= {rr.source[0]}/{rr.source[1]})"


def _header(table: TableResult) -> str:
    spec = table.spec
    return (
        f"profile `{table.profile}` · seeds {', '.join(map(str, table.seeds)) or 'none'} · "
        f"wall time of this table's own runs {format_duration(table.wall_time_s)} · paper `{spec.paper_label}`"
    )


def _failures(table: TableResult) -> list[tuple[str, int, str]]:
    return [(rr.row.id, seed, reason) for rr in table.rows for seed, reason in rr.failures.items()]


def _pending(table: TableResult) -> dict[str, str]:
    return {c.key: c.note for rr in table.rows for c in rr.cells if c.status == "pending" and c.note}


def _recorded(table: TableResult) -> list[str]:
    """One note naming the rows read from the results files of an earlier collection, not from run folders here."""
    rows = [f"{rr.row.label.strip()} (seed {', '.join(str(r.seed) for r in rr.runs if r.recorded_in)})"
            for rr in table.rows if any(r.recorded_in for r in rr.runs)]  # fmt: skip
    if not rows:
        return []
    return [f"read from the results files of an earlier collection (their run folders are not on this machine): "
            f"{'; '.join(rows)}"]  # fmt: skip


def init_text(init: Mapping[str, Any] | None) -> str:
    """What a run's weights started from, in words (see :attr:`samenav.tables.collect.SeedRun.init`)."""
    if init is None:
        return "not recorded (the run's records predate it)"
    text_init = f"; text encoder: `model.text_init={init['text_init']}`" if init.get("text_init") is not None else (
        "; text encoder: random (`model.text_init=null`)" if "text_init" in init else "")  # fmt: skip
    mode = init.get("mode")
    if mode == "pretrained":
        made = f", made by `{init['pretrain']}`" if init.get("pretrain") else ""
        return f"the pretrained checkpoint `{init.get('key') or '?'}` (`{init.get('checkpoint')}`{made})"
    if mode == "none":
        return f"no VLN pretraining (no `init_from`{text_init})"
    return f"`init_from={init.get('checkpoint')}`{text_init}"


def _inits(table: TableResult) -> list[str]:
    """One note per start the finished runs recorded, naming the rows; runs that did not start where their spec
    says (or whose start is not known) are grouped apart with the spec's ``init``."""
    groups: dict[tuple[str, str | None], list[str]] = {}
    for rr in table.rows:
        by_start: dict[tuple[str, str | None], list[int]] = {}
        for r in rr.runs:
            if r.status == "done":
                off = r.init is None or r.init.get("mode") != rr.row.init
                by_start.setdefault((init_text(r.init), rr.row.init if off else None), []).append(r.seed)
        for start, seeds in by_start.items():
            groups.setdefault(start, []).append(f"{rr.row.label.strip()} (seed {', '.join(map(str, seeds))})")
    return [f"initialisation — {text}{f' (the spec says `init: {asks}`)' if asks else ''}: {'; '.join(rows)}"
            for (text, asks), rows in groups.items()]  # fmt: skip


def to_markdown(table: TableResult) -> str:
    """The table as GitHub Markdown (group labels over their first column), then claims, failures and notes."""
    spec = table.spec
    cols: Sequence[Column] = spec.columns
    decimals = [_decimals(table, i) for i in range(len(cols))]
    head = [spec.row_header]
    prev = None
    for c in cols:
        head.append(f"{c.group if c.group != prev else ''}<br>{metric_name(c.metric)}")
        prev = c.group
    head += ["status", "n", "seeds", "wall / seed"]
    lines = [
        f"# {spec.title}",
        "",
        _header(table),
        "",
        "Cells: **ours** mean ± std over the row's n seeds (paper). *Italic*: zero-shot on a task the row did not "
        "train on.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for rr in table.rows:
        cells = []
        for c, d in zip(rr.cells, decimals):
            text = _cell_text(c, d, len(rr.seeds_done))
            cells.append(f"*{text}*" if c.zero_shot else text)
        label = rr.row.label.strip() + _source(rr, table)
        wall = "" if rr.status == "paper" else format_duration(rr.wall_time_s)
        lines.append("| " + " | ".join([label, *cells, _STATUS[rr.status], _n(rr), _seeds(rr), wall]) + " |")
    lines += ["", "## Claims of the paper", "",
              "Verdict: the 95 % interval of the claimed gap (> 0 when the claim holds; the metric's units) excludes "
              "zero on the claimed side (holds), on the other (contradicted), or not (undecided); method in "
              "docs/tables.md.", "",
              "| claim | verdict | gap [95 % interval] | how | paper's numbers |", "|---|---|---|---|---|"]  # fmt: skip
    for ours, paper, v in zip(table.claims, table.paper_claims, table.verdicts):
        lines.append(f"| {ours.claim.text} | {verdict_text(v)} | {gap_text(v)} | {verdict_how(v)} | "
                     f"{_VERDICT[paper.holds]} |")  # fmt: skip
    failures = _failures(table)
    if failures:
        lines += ["", "## Failed runs", ""]
        for rid, seed, reason in failures:
            lines += [f"- `{rid}` seed {seed}:", "", "  ```", *("  " + ln for ln in reason.splitlines()), "  ```"]
    pending = _pending(table)
    notes = [*spec.notes, *(f"not yet available — `{k}`: {why}" for k, why in pending.items())]
    notes += [f"{rr.row.label.strip()}: {rr.row.note}" for rr in table.rows if rr.row.note]
    notes += _recorded(table)
    notes += _inits(table)
    notes += _versions(table)
    if notes:
        lines += ["", "## Notes", "", *(f"- {n}" for n in notes)]
    return "\n".join(lines) + "\n"


def latex_escape(text: str) -> str:
    return "".join(_LATEX_ESCAPES.get(ch, ch) for ch in text)


def to_latex(table: TableResult) -> str:
    """A booktabs ``table`` (needs ``booktabs`` and ``xcolor``): group headers, ours with the paper in gray."""
    spec = table.spec
    cols = spec.columns
    decimals = [_decimals(table, i) for i in range(len(cols))]
    groups: list[tuple[str, int]] = []
    for c in cols:
        if groups and groups[-1][0] == c.group:
            groups[-1] = (c.group, groups[-1][1] + 1)
        else:
            groups.append((c.group, 1))
    out = [
        "% generated by samenav.tables.render; needs \\usepackage{booktabs,xcolor}",
        "\\begin{table}[t]",
        "\\centering",
        "\\resizebox{\\linewidth}{!}{%",
        "\\begin{tabular}{l" + "c" * len(cols) + "}",
        "\\toprule",
        " & " + " & ".join(f"\\multicolumn{{{n}}}{{c}}{{{latex_escape(g)}}}" for g, n in groups) + " \\\\",
    ]
    start, rules = 2, []
    for _, n in groups:
        rules.append(f"\\cmidrule(lr){{{start}-{start + n - 1}}}")
        start += n
    out.append(" ".join(rules))
    out.append(latex_escape(spec.row_header) + " & " + " & ".join(latex_escape(metric_name(c.metric)) for c in cols))
    out[-1] += " \\\\"
    out.append("\\midrule")
    for rr in table.rows:
        cells = []
        for c, d in zip(rr.cells, decimals):
            text = f"{latex_escape(ours_text(c, d))} \\textcolor{{gray}}{{({latex_escape(paper_text(c))})}}"
            cells.append(f"\\textit{{{text}}}" if c.zero_shot else text)
        label = latex_escape(rr.row.label.strip() + _source(rr, table))
        if rr.status in ("failed", "missing"):
            label += f" \\textcolor{{red}}{{[{_STATUS[rr.status]}]}}"
        out.append(label + " & " + " & ".join(cells) + " \\\\")
    out += [
        "\\bottomrule",
        "\\end{tabular}}",
        f"\\caption{{{latex_escape(spec.title)}. Ours: mean $\\pm$ std over seeds "
        f"({latex_escape(', '.join(map(str, table.seeds)))}), profile \\texttt{{{latex_escape(table.profile)}}}; "
        "paper in gray parentheses; italic: zero-shot.}",
        f"\\label{{ours:{spec.paper_label}}}",
        "\\end{table}",
    ]
    return "\n".join(out) + "\n"


def to_json(table: TableResult) -> dict[str, Any]:
    """Everything in machine-readable form (one object per row with its cells keyed by metrics key)."""
    spec = table.spec

    def cell(c: Cell) -> dict[str, Any]:
        return {
            "status": c.status,
            "mean": c.mean,
            "std": c.std,
            "n": c.n,
            "values": list(c.values),
            "paper": None if c.paper is None else float(c.paper),
            "paper_text": None if c.paper is None else c.paper.text,
            "zero_shot": c.zero_shot,
            "note": c.note,
        }

    def claim(o: ClaimResult, p: ClaimResult, v: Verdict) -> dict[str, Any]:
        return {
            "text": o.claim.text,
            "verdict": v.verdict,
            "gap": v.gap,
            "interval": None if v.interval is None else list(v.interval),
            "method": v.method,
            "n_seeds": v.n_seeds,
            "seeds_to_decide": v.seeds_to_decide,
            "verdict_note": v.note,
            "holds_on_means": o.holds,
            "detail": o.detail,
            "holds_on_paper": p.holds,
        }

    return {
        "table": spec.id,
        "title": spec.title,
        "paper_label": spec.paper_label,
        "experiment": spec.experiment,
        "profile": table.profile,
        "seeds": list(table.seeds),
        "wall_time_s": table.wall_time_s,
        "columns": [{"key": c.key, "group": c.group, "metric": c.metric} for c in spec.columns],
        "rows": [
            {
                "id": rr.row.id,
                "label": rr.row.label,
                "status": rr.status,
                "source": None if rr.source is None else "/".join(rr.source),
                "overrides": list(rr.row.overrides),
                "seeds_done": list(rr.seeds_done),
                "n": len(rr.seeds_done),
                "code": {str(r.seed): r.code for r in rr.runs if r.status == "done"},
                "init": {"spec": rr.row.init, "runs": {str(r.seed): r.init for r in rr.runs
                                                       if r.status == "done" and r.init is not None}},
                "failures": {str(s): r for s, r in rr.failures.items()},
                "wall_time_s": rr.wall_time_s,
                "cells": {c.key: cell(c) for c in rr.cells},
            }
            for rr in table.rows
        ],
        "claims": [claim(o, p, v) for o, p, v in zip(table.claims, table.paper_claims, table.verdicts)],
        "code_versions": {k: list(v) for k, v in table.versions.items()},
        "notes": list(spec.notes),
    }


def to_json_text(table: TableResult) -> str:
    return json.dumps(to_json(table), indent=2, ensure_ascii=False) + "\n"
