"""Collection from metrics.json files the test writes, claims on our numbers, and the three output formats."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

from samenav.tables.claims import check_claim
from samenav.tables.collect import collect_table, mean_std, read_metrics
from samenav.tables.render import to_json, to_latex, to_markdown
from samenav.tables.spec import Claim, TableSpec

R2R_SR, REV_SR, REV_SPL = "val_unseen/r2r/sr", "val_unseen/reverie/sr", "val_unseen/reverie/spl"


def _metrics(spec: TableSpec, base: float) -> dict[str, float]:
    return {c.key: base + i for i, c in enumerate(spec.columns)}


def test_mean_std_over_seeds_is_exact(specs, write_run, tmp_path: Path) -> None:
    spec = specs["balance"]
    for seed, v in zip((0, 1, 2), (70.0, 72.0, 77.0)):
        write_run("balance", "lambda_0_2", seed, {**_metrics(spec, 1.0), R2R_SR: v}, run={"wall_time_s": 10.0 + seed})
    table = collect_table(spec, tmp_path / "runs", "smoke", (0, 1, 2))
    rr = next(r for r in table.rows if r.row.id == "lambda_0_2")
    cell = next(c for c in rr.cells if c.key == R2R_SR)
    assert rr.status == "done" and rr.seeds_done == (0, 1, 2)
    assert cell.values == (70.0, 72.0, 77.0) and cell.mean == 73.0 and cell.n == 3
    assert math.isclose(cell.std, math.sqrt(13.0), rel_tol=1e-12)  # sample std, ddof = 1
    assert float(cell.paper) == 73.61
    assert rr.wall_time_s == 11.0
    assert mean_std([5.0]) == (5.0, None)
    # rows nobody ran say so; the reused SAME row reads moe_routing's runs
    reused = next(r for r in table.rows if r.row.id == "lambda_0_8")
    assert reused.status == "missing" and reused.source == ("moe_routing", "same")
    assert all(c.status == "no_run" and c.mean is None for c in reused.cells)


def test_failed_row_is_rendered_with_its_reason(specs, write_run, tmp_path: Path) -> None:
    spec = specs["balance"]
    write_run("balance", "lambda_0_2", 0, _metrics(spec, 1.0))
    reason = "exit status 1\nRuntimeError: CUDA out of memory"
    write_run("balance", "lambda_0_5", 0, record={"status": "failed", "reason": reason})
    # the trainer's own failure record (metrics.json with run.status = failed) also counts as failed
    write_run("balance", "lambda_1_0", 0, {R2R_SR: 1.0}, run={"status": "failed", "error": "NaN loss at step 7 (r2r)"})
    table = collect_table(spec, tmp_path / "runs", "smoke", (0,))
    status = {r.row.id: r.status for r in table.rows}
    assert status == {"lambda_0_2": "done", "lambda_0_5": "failed", "lambda_0_8": "missing", "lambda_1_0": "failed"}
    md = to_markdown(table)
    assert "FAILED" in md and "CUDA out of memory" in md and "NaN loss at step 7" in md
    assert "## Failed runs" in md
    js = to_json(table)
    rows = {r["id"]: r for r in js["rows"]}
    assert rows["lambda_0_5"]["failures"] == {"0": reason}
    assert rows["lambda_0_5"]["cells"][R2R_SR]["mean"] is None
    assert "[FAILED]" in to_latex(table)


def test_partial_seeds_and_absent_keys(specs, write_run, tmp_path: Path) -> None:
    spec = specs["balance"]
    m = _metrics(spec, 0.0)
    del m["val_unseen/objnav/tl"]
    write_run("balance", "lambda_0_2", 0, m)
    write_run("balance", "lambda_0_2", 1, record={"status": "failed", "reason": "boom"})
    table = collect_table(spec, tmp_path / "runs", "smoke", (0, 1))
    rr = table.rows[0]
    assert rr.status == "partial" and rr.seeds_done == (0,) and rr.failures == {1: "boom"}
    cell = next(c for c in rr.cells if c.key == "val_unseen/objnav/tl")
    assert cell.status == "absent" and "n/a" in to_markdown(table)


def test_claims_hold_and_fail_on_our_numbers(specs, write_run, tmp_path: Path) -> None:
    spec = specs["balance"]
    for row, rev in (("lambda_0_2", 30.0), ("lambda_0_5", 35.0), ("lambda_1_0", 40.0)):
        write_run("balance", row, 0, {**_metrics(spec, 0.0), REV_SR: rev, REV_SPL: rev})
    write_run("moe_routing", "same", 0, {**_metrics(spec, 0.0), REV_SR: 38.0, REV_SPL: 20.0})
    table = collect_table(spec, tmp_path / "runs", "smoke", (0,))
    verdicts = {c.claim.text: c.holds for c in table.claims}
    assert verdicts["lambda = 0.2 is worst (lowest REVERIE SR)"] is True
    assert verdicts["The default lambda = 0.8 beats lambda = 0.2 on REVERIE SR and SPL"] is False  # SPL 20 < 30
    assert all(c.holds is True for c in table.paper_claims)
    md = to_markdown(table)
    # one seed and no per-episode results: the interval verdict says so instead of inventing an interval
    assert "? undecided (no per-episode results)" in md and "✓ holds |" in md  # the latter: the paper's numbers
    assert all(v.verdict == "undecided (no per-episode results)" and v.interval is None for v in table.verdicts)


def test_claim_kinds_ties_means_and_missing() -> None:
    values = {"a": {"x/t/sr": 50.0, "x/t/ne": 3.0}, "b": {"x/t/sr": 50.0, "x/t/ne": 4.0}, "c": {"x/t/sr": 40.0}}
    rows = ("a", "b", "c")
    best = Claim("a best", "best", "a", ("x/t/sr",))
    assert check_claim(best, values, rows).holds is True  # a tie still counts as best
    assert check_claim(Claim("a best", "best", "a", ("x/t/sr",), strict=True), values, rows).holds is False
    lower = Claim("a lower NE", "better", "a", ("x/t/ne",), ("b",), strict=True)
    assert check_claim(lower, values, rows).holds is True  # NE: lower is better
    mean = Claim("c worst", "worst", "c", ("x/t/sr",), reduce="mean")
    assert check_claim(mean, values, rows).gap == 10.0
    missing = check_claim(Claim("a best ne", "best", "a", ("x/t/ne",)), values, rows)
    assert missing.holds is None and "no number for c" in missing.detail


def test_a_claim_on_numbers_that_are_all_equal_is_undetermined() -> None:
    """Untrained runs score 0 everywhere; "ties count" must not read that as the paper's claim holding."""
    values = {"a": {"x/t/sr": 0.0, "x/t/spl": 0.0}, "b": {"x/t/sr": 0.0, "x/t/spl": 0.0}}
    for kind in ("best", "worst"):
        result = check_claim(Claim("a", kind, "a", ("x/t/sr", "x/t/spl")), values, ("a", "b"))
        assert result.holds is None and result.verdict == "undetermined" and "same number" in result.detail
    values["b"]["x/t/spl"] = -1.0  # one number differs: the tie on SR counts, a is best
    assert check_claim(Claim("a", "best", "a", ("x/t/sr", "x/t/spl")), values, ("a", "b")).holds is True


def test_output_shapes(specs, write_run, tmp_path: Path) -> None:
    spec = specs["data_mixture"]
    write_run("data_mixture", "r2r", 0, _metrics(spec, 10.0))
    table = collect_table(spec, tmp_path / "runs", "smoke", (0,))
    n_cols = len(spec.columns)
    md = to_markdown(table).splitlines()
    head = next(i for i, ln in enumerate(md) if ln.startswith("| Training data"))
    body = md[head + 2 : head + 2 + len(spec.rows)]
    assert all(ln.count(" | ") == n_cols + 4 for ln in [md[head], *body])  # label + cells + status, n, seeds, wall
    assert "*14.00 (19.61)*" in body[0]  # R2R-only model on REVERIE: zero-shot, italic; decimals as the paper's TL
    assert body[0].startswith("| R2R | 10.00 (14.33)")
    tex = to_latex(table)
    assert "\\begin{tabular}{l" + "c" * n_cols + "}" in tex
    rows_tex = [ln for ln in tex.splitlines() if ln.endswith("\\\\") and not ln.startswith(" &")][1:]
    assert len(rows_tex) == len(spec.rows) and all(ln.count(" & ") == n_cols for ln in rows_tex)
    assert "\\textit{14.00 \\textcolor{gray}{(19.61)}}" in tex
    js = json.loads(json.dumps(to_json(table)))
    assert [r["id"] for r in js["rows"]] == [r.id for r in spec.rows]
    assert all(len(r["cells"]) == n_cols for r in js["rows"])
    assert js["rows"][0]["cells"]["val_unseen/reverie/tl"] == {
        "status": "ok", "mean": 14.0, "std": None, "n": 1, "values": [14.0], "paper": 19.61,
        "paper_text": "19.61", "zero_shot": True, "note": None,
    }  # fmt: skip
    assert js["profile"] == "smoke" and js["seeds"] == [0] and len(js["claims"]) == len(spec.claims)


def test_pending_cells_say_not_yet_available(specs, write_run, tmp_path: Path) -> None:
    ce = {"val_unseen/r2r_ce/ne": 6.0, "val_unseen/r2r_ce/sr": 30.0, "val_unseen/r2r_ce/spl": 25.0}
    write_run("main", "same", 0, {"val_unseen/r2r/sr": 50.0, **ce})  # a run from before objnav_ce existed
    real = collect_table(specs["continuous"], tmp_path / "runs", "smoke", (0,))
    same = next(r for r in real.rows if r.row.id == "same")
    status = {c.key: c.status for c in same.cells}
    assert same.status == "done" and {status[k] for k in ce} == {"ok"}  # R2R-CE: run in the continuous env
    assert {v for k, v in status.items() if "objnav_ce" in k} == {"absent"}  # the run wrote no such key: n/a
    # a column group whose capability does not exist yet says so instead
    why = "continuous ObjectNav is not built"
    spec = specs["continuous"]
    spec = replace(spec, groups=tuple(replace(g, pending=why) if g.task == "objnav_ce" else g for g in spec.groups))
    table = collect_table(spec, tmp_path / "runs", "smoke", (0,))
    same = next(r for r in table.rows if r.row.id == "same")
    assert {c.status for c in same.cells if "objnav_ce" in c.key} == {"pending"}
    md = to_markdown(table)
    assert "*not yet available (43)*" in md and why in md
    assert all(c.holds is None for c in table.claims)  # never judged without numbers
    paper_only = next(r for r in table.rows if r.row.id == "navid")
    assert paper_only.status == "paper" and "– (5.47)" in md


def test_metrics_file_forms(tmp_path: Path) -> None:
    flat = tmp_path / "flat.json"
    data = {"val_unseen/r2r/sr": 1, "val_unseen/score": 3, "test/r2r/ne": None, "run": {"seed": 2}}
    flat.write_text(json.dumps(data))  # split/score and null (non-finite) metrics are not table cells
    assert read_metrics(flat) == ({"val_unseen/r2r/sr": 1.0}, {"seed": 2})
    nested = tmp_path / "nested.json"
    nested.write_text(json.dumps({"metrics": {"val_unseen": {"r2r": {"sr": 5}}}, "info": {"wall_time_s": 4}}))
    assert read_metrics(nested) == ({"val_unseen/r2r/sr": 5.0}, {"wall_time_s": 4})
