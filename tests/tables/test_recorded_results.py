"""Committed tables outlive the run folders behind them: a checkout without those folders re-renders, re-judges and
extends the tables from the recorded JSON, never dropping a row that was measured, and a damaged file is named."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from samenav.tables.collect import collect_table, recorded_runs
from samenav.tables.render import to_json, to_json_text, to_markdown
from samenav.tables.reproduce import parse_options, reproduce
from samenav.tables.spec import TableSpec

REV_SR = "val_unseen/reverie/sr"


def _metrics(spec: TableSpec, base: float) -> dict[str, float]:
    return {c.key: base + i / 7 for i, c in enumerate(spec.columns)}


@pytest.fixture
def recorded(specs, write_run, tmp_path: Path) -> Path:
    """Two seeds of three balance rows (one of them reused from moe_routing) collected into results/smoke/*.json,
    then the run folders deleted, as on a fresh checkout."""
    spec = specs["balance"]
    for seed in (0, 1):
        for row, rev in (("lambda_0_2", 30.0), ("lambda_0_5", 35.0)):
            write_run("balance", row, seed, {**_metrics(spec, seed), REV_SR: rev + seed}, run={"wall_time_s": 60.0})
        write_run("moe_routing", "same", seed, {**_metrics(spec, 2.0), REV_SR: 40.0 - seed})
    write_run("balance", "lambda_1_0", 0, record={"status": "failed", "reason": "boom"})
    out = tmp_path / "results" / "smoke"
    out.mkdir(parents=True)
    for t in ("balance", "moe_routing"):
        (out / f"{t}.json").write_text(to_json_text(collect_table(specs[t], tmp_path / "runs", "smoke", (0, 1))))
    shutil.copytree(tmp_path / "runs", tmp_path / "runs_before")
    shutil.rmtree(tmp_path / "runs")
    return out


def test_rows_without_run_folders_keep_their_recorded_numbers(specs, recorded: Path, tmp_path: Path) -> None:
    before = collect_table(specs["balance"], tmp_path / "runs_before", "smoke", (0, 1))
    runs = recorded_runs(recorded, specs, tmp_path / "runs", "smoke")
    rows = ("balance", "lambda_0_2"), ("balance", "lambda_0_5"), ("moe_routing", "same")
    assert set(runs) == {(t, r, s) for t, r in rows for s in (0, 1)} | {("balance", "lambda_1_0", 0)}
    assert runs["balance", "lambda_1_0", 0].status == "failed"
    after = collect_table(specs["balance"], tmp_path / "runs", "smoke", (0, 1), runs)
    assert to_json(after)["rows"] == to_json(before)["rows"]  # cells, seeds, failures, wall times, sources
    assert [c.holds for c in after.claims] == [c.holds for c in before.claims]
    assert after.wall_time_s == before.wall_time_s == 240.0
    assert {rr.row.id: rr.status for rr in after.rows} == {
        "lambda_0_2": "done", "lambda_0_5": "done", "lambda_0_8": "done", "lambda_1_0": "failed"
    }  # fmt: skip
    assert after.rows[3].failures == {0: "boom"}
    md = to_markdown(after)
    assert "read from the results files of an earlier collection" in md and "0.2 (seed 0, 1); 0.5 (seed 0, 1)" in md


def test_a_run_folder_wins_over_the_record(specs, recorded: Path, write_run, tmp_path: Path) -> None:
    write_run("balance", "lambda_0_2", 1, record={"status": "failed", "reason": "rerun crashed"})
    runs = recorded_runs(recorded, specs, tmp_path / "runs", "smoke")
    rr = collect_table(specs["balance"], tmp_path / "runs", "smoke", (0, 1), runs).rows[0]
    assert rr.status == "partial" and rr.seeds_done == (0,) and rr.failures == {1: "rerun crashed"}


def test_a_row_whose_overrides_changed_is_not_the_recorded_row(specs, recorded: Path, tmp_path: Path) -> None:
    data = json.loads((recorded / "balance.json").read_text())
    data["rows"][0]["overrides"] = ["moe.balance_coef=0.3"]  # the spec's row is now something else
    (recorded / "balance.json").write_text(json.dumps(data))
    runs = recorded_runs(recorded, specs, tmp_path / "runs", "smoke")
    assert ("balance", "lambda_0_2", 0) not in runs and ("balance", "lambda_0_5", 0) in runs


def test_collect_only_rewrites_the_committed_tables_unchanged(specs, recorded: Path, tmp_path: Path) -> None:
    committed = (recorded / "balance.json").read_text()
    opts = parse_options(["profile=smoke", "seeds=[0,1]", "collect_only=true", "tables=[balance]",
                          f"runs_dir={tmp_path / 'runs'}", f"results_dir={tmp_path / 'results'}"])  # fmt: skip
    lines: list[str] = []
    summary = reproduce(opts, log=lines.append)
    assert (recorded / "balance.json").read_text() == committed
    assert any("7 run(s) read from" in ln for ln in lines)
    assert [rr.status for rr in summary.tables[0].rows] == ["done", "done", "done", "failed"]
    assert "| 3/4 | 1 | 0 |" in (recorded / "README.md").read_text()


def test_a_damaged_results_file_stops_reproduce_before_any_run(recorded: Path, tmp_path: Path) -> None:
    (recorded / "moe_routing.json").write_text('{"rows": [{"id": "same"')
    opts = parse_options(["profile=smoke", "tables=[balance]", f"runs_dir={tmp_path / 'runs'}",
                          f"results_dir={tmp_path / 'results'}", "train_module=does.not.exist"])  # fmt: skip
    with pytest.raises(SystemExit, match=r"moe_routing\.json: unreadable results file .*move it away"):
        reproduce(opts, log=lambda _: None)
    assert not (tmp_path / "runs").exists()  # nothing was launched


@pytest.mark.parametrize("profile", ["smoke", "quick"])
def test_the_committed_tables_render_from_their_records(specs, profile: str, tmp_path: Path) -> None:
    """What ``collect_only=true`` writes on a checkout without run folders is the committed text, byte for byte (a
    spec or renderer change shows up here until the tables are re-rendered). Table 5 is left out: its spec changes
    with the continuous environment, which re-renders it."""
    from samenav.tables.reproduce import ROOT

    out = ROOT / "experiments" / "results" / profile
    runs = recorded_runs(out, specs, tmp_path, profile)
    for sid, spec in specs.items():
        if sid == "continuous":
            continue
        committed = json.loads((out / f"{sid}.json").read_text())
        table = collect_table(spec, tmp_path, profile, tuple(committed["seeds"]), runs)
        assert to_json_text(table) == (out / f"{sid}.json").read_text(), sid
        assert to_markdown(table) == (out / f"{sid}.md").read_text(), sid
