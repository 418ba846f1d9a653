"""Tables from runs with per-episode results: interval verdicts, and the records a table refuses (a wall-clock
budget, a config hash that does not match, per-episode results that do not match metrics.json, mixed code
versions)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from samenav.tables.collect import MixedVersionsError, collect_table
from samenav.tables.render import to_json, to_markdown
from samenav.tables.reproduce import Options, reproduce
from samenav.train.results import EPISODES_FILE, config_hash, episode_means, write_episodes

REV_SR, REV_SPL = "val_unseen/reverie/sr", "val_unseen/reverie/spl"
BEATS = "The default lambda = 0.8 beats lambda = 0.2 on REVERIE SR and SPL"
CODE = {"commit": "a" * 40, "dirty": False, "version": "a" * 12}


def episodes_for(rng: np.random.Generator, keys: list[str], rate: float, n: int = 120) -> list[dict]:
    """Per-episode lines for every key: successes at ``rate`` (rates in percent, as metrics.json)."""
    lines: dict[tuple[str, str, str], dict] = {}
    for key in keys:
        split, task, metric = key.split("/")
        values = 100.0 * (rng.random(n) < rate) if metric != "tl" else rng.uniform(5, 15, n)
        for i, v in enumerate(values):
            ident = f"ep{i:03d}"
            line = lines.setdefault((split, task, ident), {"split": split, "task": task, "instr_id": ident})
            line[metric] = float(v)
    return list(lines.values())


@pytest.fixture
def write_full_run(specs, write_run):
    """A run like the trainer writes it: metrics = the per-episode means, config + hash, code version, budget."""
    spec = specs["balance"]
    keys = [c.key for c in spec.columns]

    def write(table: str, row: str, seed: int, rate: float, **run: object) -> Path:
        rng = np.random.default_rng(seed * 1000 + int(rate * 100))
        lines = episodes_for(rng, keys, rate)
        config = {"seed": seed, "row": row}
        info = {"config": config, "config_hash": config_hash(config), "code": CODE, "budget": "steps", **run}
        path = write_run(table, row, seed, episode_means(lines), run=info)
        write_episodes(path / EPISODES_FILE, lines)
        return path

    return write


def test_per_episode_runs_get_intervals_and_verdicts(specs, write_full_run, tmp_path: Path) -> None:
    spec = specs["balance"]
    for seed in (0, 1):
        write_full_run("balance", "lambda_0_2", seed, 0.2)
        write_full_run("moe_routing", "same", seed, 0.8)
    table = collect_table(spec, tmp_path / "runs", "smoke", (0, 1))
    verdict = dict(zip((c.text for c in spec.claims), table.verdicts))[BEATS]
    assert verdict.verdict == "holds" and verdict.interval[0] > 0 and verdict.n_seeds == 2
    assert "paired by episode" in verdict.method
    md = to_markdown(table)
    assert "✓ holds" in md and "[+" in md and f"code version of the runs: `{'a' * 12}`" in md
    js = to_json(table)
    claim = next(c for c in js["claims"] if c["text"] == BEATS)
    assert claim["verdict"] == "holds" and len(claim["interval"]) == 2 and claim["n_seeds"] == 2
    row = next(r for r in js["rows"] if r["id"] == "lambda_0_2")
    assert row["n"] == 2 and row["code"] == {"0": "a" * 12, "1": "a" * 12}
    assert js["code_versions"] == {"a" * 12: ["balance/lambda_0_2/seed0", "balance/lambda_0_2/seed1",
                                              "moe_routing/same/seed0", "moe_routing/same/seed1"]}  # fmt: skip
    cell = row["cells"][REV_SR]
    assert cell["n"] == 2 and cell["std"] is not None


@pytest.mark.parametrize(("damage", "reason"), [
    ("budget", "trained on a wall-clock budget"),
    ("hash", "is not the hash of run.config"),
    ("episodes", "the per-episode mean is"),
])  # fmt: skip
def test_records_a_table_refuses(specs, write_full_run, tmp_path: Path, damage: str, reason: str) -> None:
    path = write_full_run("balance", "lambda_0_2", 0, 0.3, **({"budget": "time"} if damage == "budget" else {}))
    data = json.loads((path / "metrics.json").read_text())
    if damage == "hash":
        data["run"]["config"]["seed"] = 7
    if damage == "episodes":
        data[REV_SR] += 1.0
    (path / "metrics.json").write_text(json.dumps(data))
    table = collect_table(specs["balance"], tmp_path / "runs", "smoke", (0,))
    rr = next(r for r in table.rows if r.row.id == "lambda_0_2")
    assert rr.status == "failed" and rr.runs[0].refused and reason in rr.runs[0].reason
    assert all(c.mean is None for c in rr.cells)  # never averaged in
    assert reason in to_markdown(table)


def test_mixed_code_versions_are_refused_unless_allowed(specs, write_full_run, tmp_path: Path, capsys) -> None:
    write_full_run("balance", "lambda_0_2", 0, 0.3)
    other = {"commit": "b" * 40, "dirty": True, "version": "b" * 12 + "+dirty.0123abcd"}
    write_full_run("moe_routing", "same", 0, 0.5, code=other)
    with pytest.raises(MixedVersionsError, match=r"table balance: its runs come from 2 code versions .*bbbb"):
        collect_table(specs["balance"], tmp_path / "runs", "smoke", (0,))
    table = collect_table(specs["balance"], tmp_path / "runs", "smoke", (0,), allow_mixed_versions=True)
    md = to_markdown(table)
    assert "**mixed code versions**" in md and "balance/lambda_0_2/seed0" in md and "moe_routing/same/seed0" in md
    # reproduce: exit status 2, one line naming the table, nothing written
    results = tmp_path / "results"
    opts = Options(profile="smoke", seeds=(0,), collect_only=True, runs_dir=tmp_path / "runs", results_dir=results)
    with pytest.raises(SystemExit) as err:
        reproduce(opts, log=lambda _: None)
    assert err.value.code == 2 and "allow_mixed_versions=true" in capsys.readouterr().err
    assert not results.exists()
    summary = reproduce(Options(**{**opts.__dict__, "allow_mixed_versions": True}), log=lambda _: None)
    assert (results / "smoke" / "balance.md").is_file() and summary.tables


def test_a_mix_in_another_table_does_not_block_the_selected_one(specs, write_full_run, tmp_path: Path) -> None:
    write_full_run("balance", "lambda_0_2", 0, 0.3)
    other = {"commit": "b" * 40, "dirty": False, "version": "b" * 12}
    write_full_run("moe_routing", "same", 0, 0.5, code=other)  # balance now mixes two versions
    results = tmp_path / "results"
    opts = Options(profile="smoke", seeds=(0,), collect_only=True, runs_dir=tmp_path / "runs", results_dir=results,
                   tables=("continuous",))  # fmt: skip
    reproduce(opts, log=lambda _: None)
    assert (results / "smoke" / "continuous.md").is_file()
    assert not (results / "smoke" / "balance.md").exists()  # not selected, not written
    index = (results / "smoke" / "README.md").read_text()
    assert "(runs of 2 code versions)" in index.split("Table 7")[1].splitlines()[0]
