"""``make reproduce-tables PROFILE=smoke`` end to end: the plan covers every row of every table, real training jobs
feed the tables, one failing job does not lose the others, finished runs are reused, and every table comes out
with the paper's rows and columns in Markdown, LaTeX and JSON.

The whole smoke sweep (24 training runs) is too slow for CI on two cores, so the real-path test trains one source
row (Table 2's SAME run, which also backs Tables 3, 6 and 7) with a shortened schedule, makes one row fail, and
checks the full row / column structure of all tables, the rows it did not run included.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from samenav.tables.reproduce import paper_order
from samenav.tables.spec import TableSpec, run_rows, source

ROOT = Path(__file__).resolve().parents[2]
SPECS_DIR = ROOT / "experiments" / "specs"
# A shortened smoke schedule: 1 step, small evaluation (the profile itself stays smoke).
FAST = [
    "logger=csv",
    "trainer.max_steps=1",
    "data.batch_size=2",
    "data.val_max_episodes=2",
    "eval_splits=[val_unseen]",
    "++eval_max_episodes=4",
    "report=false",  # each row's run report has its own tests (tests/report)
]
# The smoke pretraining the `init: pretrained` rows start from, shortened the same way (its cache in tmp_path).
PRETRAIN_FAST = ["logger=csv", "trainer.max_steps=1",
                 "trainer.val_check_interval=1", "data.batch_size=2", "data.heldout_max_episodes=2"]  # fmt: skip


def _pretrain_overrides(tiny_world: Path, tmp_path: Path) -> str:
    return f"pretrain_overrides=[{','.join([*PRETRAIN_FAST, f'data.root={tiny_world}', f'paths.data_dir={tmp_path}'])}]"


def _reproduce(*args: str, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "samenav.tables.reproduce", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False)


def test_make_target_plans_every_run_row_once_per_seed(specs: dict[str, TableSpec], tmp_path: Path) -> None:
    args = f"dry_run=true runs_dir={tmp_path / 'runs'} results_dir={tmp_path / 'results'}"
    out = subprocess.run(
        ["make", "-s", "reproduce-tables", "PROFILE=smoke", "SEEDS=0,1", f"ARGS={args}", f"PY={sys.executable}"],
        cwd=ROOT, capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    sources = [(s.id, r.id) for s, r in run_rows(specs)]
    assert len(sources) == 24  # Tables 1-4, 6, 7: every row the paper trains, shared SAME runs counted once
    assert f"{2 * len(sources)} run(s) to do, 0 reused" in out
    commands = [ln.strip() for ln in out.splitlines() if " -m samenav.train " in ln]
    assert len(commands) == 2 * len(sources)
    for table, rid in sources:
        spec, row = specs[table], specs[table].row(rid)
        for seed in (0, 1):
            want = f"-m samenav.train profile=smoke seed={seed} +experiment={spec.experiment}"
            mine = [c for c in commands if c.endswith(f"/smoke/{table}/{rid}/seed{seed}")]
            assert len(mine) == 1 and want in mine[0], (table, rid, seed)
            assert all(o in mine[0] for o in row.overrides)
    # reused rows (Tables 3, 5, 6, 7 and the supplementary table) are read from their source, never trained twice
    assert not any("/smoke/balance/lambda_0_8/" in c or "/smoke/continuous/" in c for c in commands)


@pytest.mark.slow
def test_smoke_tables_from_real_runs(specs: dict[str, TableSpec], tiny_world: Path, tmp_path: Path) -> None:
    specs_dir = tmp_path / "specs"
    shutil.copytree(SPECS_DIR, specs_dir)
    text = (specs_dir / "balance.yaml").read_text()
    bad = text.replace("overrides: [moe.balance_coef=0.2]", "overrides: [moe/routing=no_such_routing]")
    assert bad != text
    (specs_dir / "balance.yaml").write_text(bad)  # this job fails (before training)
    runs, results = tmp_path / "runs", tmp_path / "results"
    common = [
        "profile=smoke", f"specs_dir={specs_dir}", f"runs_dir={runs}", f"results_dir={results}",
        f"train_overrides=[{','.join([*FAST, f'data.root={tiny_world}'])}]", _pretrain_overrides(tiny_world, tmp_path),
    ]  # fmt: skip
    first = _reproduce(*common, "seeds=[0,1]", "jobs=2", "only=[balance/lambda_0_2,moe_routing/same]")
    log = first.stdout + first.stderr
    assert first.returncode == 1, log  # a failed job makes the exit status 1 ...
    assert "balance/lambda_0_2/seed0: failed" in log and "moe_routing/same/seed0: done" in log, log  # ... not the rest
    assert "moe_routing/same/seed1: done" in log, log

    out = results / "smoke"
    for sid, spec in specs.items():
        js = json.loads((out / f"{sid}.json").read_text())
        assert [r["id"] for r in js["rows"]] == [r.id for r in spec.rows], sid
        assert [c["key"] for c in js["columns"]] == [c.key for c in spec.columns], sid
        assert len(js["claims"]) == len(spec.claims), sid
        for r in js["rows"]:
            row = spec.row(r["id"])
            assert list(r["cells"]) == [c.key_for(row) for c in spec.columns], (sid, r["id"])
            src = source(spec, row)
            want = "paper" if src is None else ("done" if src == ("moe_routing", "same") else None)
            if (sid, r["id"]) == ("balance", "lambda_0_2"):
                want = "failed"
            assert r["status"] == (want or "missing"), (sid, r["id"], r["status"])
        md = (out / f"{sid}.md").read_text()
        assert md.count("\n| ") == len(spec.rows) + 1 + len(spec.claims) + 1, sid  # the two tables: rows, claims
        tex = (out / f"{sid}.tex").read_text()
        assert tex.count("\\\\\n") == len(spec.rows) + 2, sid  # group header + metric header + one per row
        assert (out / f"{sid}.png").exists() == bool(spec.figure_metrics), sid

    routing = json.loads((out / "moe_routing.json").read_text())
    same = next(r for r in routing["rows"] if r["id"] == "same")  # trained on seeds 0 and 1
    cells = same["cells"]
    assert all(c["status"] == "ok" and c["n"] == 2 and c["std"] is not None
               for k, c in cells.items() if k.endswith(("/sr", "/spl", "/tl")))  # fmt: skip
    assert all(c["status"] in ("ok", "absent") for c in cells.values())  # absent: metric not scored for that task
    assert same["wall_time_s"] > 0 and same["seeds_done"] == [0, 1] and same["n"] == 2
    assert len(set(same["code"].values())) == 1  # both seeds ran one code version
    # every claim has a verdict; those needing rows that did not run say which rows, with no interval
    for claim in routing["claims"]:
        assert claim["verdict"] in ("holds", "contradicted", "undecided"), claim
        assert claim["interval"] is None and "no finished run" in claim["verdict_note"], claim
    md = (out / "moe_routing.md").read_text()
    assert "| gap [95 % interval] |" in md and "± " in md
    # the interval tool on the two real runs: seed 0 against seed 1, and the row (both seeds) against seed 0
    row_dir = runs / "smoke" / "moe_routing" / "same"
    cmp = subprocess.run([sys.executable, "-m", "samenav.tables.compare", str(row_dir / "seed0"),
                          str(row_dir / "seed1"), "--task", "r2r", "--task", "objnav", "--n-boot", "300"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert cmp.returncode == 0, cmp.stderr
    lines = [ln for ln in cmp.stdout.splitlines() if ln.startswith("val_unseen/")]
    assert len(lines) == 2 and all("A - B = " in ln and "[" in ln and "(n=1)" in ln for ln in lines), cmp.stdout
    group = subprocess.run([sys.executable, "-m", "samenav.tables.compare", str(row_dir), str(row_dir / "seed0"),
                            "--metric", "spl"], cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert group.returncode == 0 and "A: 2 run(s), B: 1 run(s)" in group.stdout, group.stderr
    failed_dir = runs / "smoke" / "balance" / "lambda_0_2" / "seed0"
    bad = subprocess.run([sys.executable, "-m", "samenav.tables.compare", str(row_dir), str(failed_dir)],
                         cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert bad.returncode == 2 and str(failed_dir) in bad.stderr and "Traceback" not in bad.stderr
    balance_js = json.loads((out / "balance.json").read_text())
    failed = next(r for r in balance_js["rows"] if r["id"] == "lambda_0_2")
    assert "no_such_routing" in failed["failures"]["0"]
    assert "no_such_routing" in (out / "balance.md").read_text()
    reused = next(r for r in balance_js["rows"] if r["id"] == "lambda_0_8")
    assert reused["cells"] == same["cells"]  # Table 7's lambda = 0.8 row is Table 2's SAME run
    assert list((out / "routing").glob("moe_routing__same.png"))  # expert usage per task and step
    assert "moe_routing" in (out / "README.md").read_text()

    # the SAME row started from the smoke pretraining, made once when the sweep started, and the table names it
    record = json.loads((runs / "smoke" / "moe_routing" / "same" / "seed0" / "run.json").read_text())
    start = tmp_path / record["init"]["checkpoint"]
    assert record["init"]["mode"] == "pretrained" and start.is_file() and start.parent.parent == tmp_path / "pretrained"
    assert record["init"]["key"] == start.parent.name and start.parent.name.startswith("smoke-")
    config = json.loads((runs / "smoke" / "moe_routing" / "same" / "seed1" / "config.json").read_text())
    assert Path(config["init_from"]) == start
    assert f"initialisation — the pretrained checkpoint `{start.parent.name}`" in (out / "moe_routing.md").read_text()
    assert "pretraining the initialisation" in log and log.count("pretraining the initialisation") == 1

    metrics = runs / "smoke" / "moe_routing" / "same" / "seed0" / "metrics.json"
    stamp = metrics.stat().st_mtime_ns
    again = _reproduce(*common, "seeds=[0,1]", "only=[moe_routing/same]", "tables=[moe_routing]", timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "0 run(s) to do, 2 reused" in again.stdout and metrics.stat().st_mtime_ns == stamp  # resumable
    index = (out / "README.md").read_text()  # rewritten by a one-table invocation: every table keeps its line
    assert [t for t in paper_order(specs) if f"]({t}.md)" in index] == paper_order(specs)
    assert index.index("](balance.md)") > index.index("](moe_routing.md)")  # the paper's order: Table 7 after Table 2


@pytest.mark.slow
def test_hydra_launcher_runs_one_row_as_a_one_job_multirun(tiny_world: Path, tmp_path: Path) -> None:
    """The cluster path (``hydra_launcher=submitit_slurm``) with Hydra's basic launcher: only the row, not the sweep."""
    runs, results = tmp_path / "runs", tmp_path / "results"
    done = _reproduce(
        "profile=smoke", f"runs_dir={runs}", f"results_dir={results}", "hydra_launcher=basic", "tables=[balance]",
        "only=[balance/lambda_1_0]", f"train_overrides=[{','.join([*FAST, f'data.root={tiny_world}'])}]",
        _pretrain_overrides(tiny_world, tmp_path),
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    run = runs / "smoke" / "balance" / "lambda_1_0" / "seed0"
    assert (run / "multirun.yaml").is_file()  # it went through the launcher ...
    assert [p.name for p in (runs / "smoke" / "balance").iterdir()] == ["lambda_1_0"]  # ... as one job
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["run"]["status"] == "done"
    assert json.loads((run / "config.json").read_text())["moe"]["balance_coef"] == 1.0  # the row's override
    rows = {r["id"]: r for r in json.loads((results / "smoke" / "balance.json").read_text())["rows"]}
    assert rows["lambda_1_0"]["status"] == "done" and rows["lambda_0_2"]["status"] == "missing"
    # the same (real) Hydra job folder, imported into another run layout, is recognised as this row
    other = tmp_path / "imported"
    imported = _reproduce("profile=smoke", f"runs_dir={other}", f"results_dir={results}", "collect_only=true",
                          "tables=[balance]", f"import_from={run}", timeout=300)  # fmt: skip
    assert imported.returncode == 0, imported.stdout + imported.stderr
    assert (other / "smoke" / "balance" / "lambda_1_0" / "seed0" / "metrics.json").is_file(), imported.stdout
