"""The reproduce command line: Hydra overrides with list values survive ``train_overrides``, bad options fail
naming the option, profiles bring their seeds, and a cluster launcher turns each job into a one-job multirun."""

from __future__ import annotations

from pathlib import Path

import pytest

from samenav.tables.reproduce import output_overrides, paper_order, parse_options, plan, split_list
from samenav.tables.spec import TableSpec


def test_list_options_split_outside_brackets_only() -> None:
    assert split_list("[logger=csv,eval_splits=[val_unseen,test],+x={a:1,b:2}]") == [
        "logger=csv", "eval_splits=[val_unseen,test]", "+x={a:1,b:2}"
    ]  # fmt: skip
    assert split_list("moe_routing/same") == ["moe_routing/same"] and split_list("[]") == []
    opts = parse_options(["profile=quick", "seeds=[3,4]", "train_overrides=[trainer=gpu]", "force=true", "jobs=2"])
    assert (opts.seeds, opts.train_overrides, opts.force, opts.jobs) == ((3, 4), ("trainer=gpu",), True, 2)
    assert parse_options(["profile=quick"]).seeds == (0, 1, 2)  # quick: three seeds unless told
    assert parse_options([]).train_overrides == ("logger=csv",)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["seedz=[0]"], "unknown option"),
        (["seeds=[a]"], "seeds="),
        (["force=maybe"], "force="),
        (["profile"], "expected key=value"),
        (["launcher=inprocess", "jobs=2"], "one job at a time"),
        (["seeds=[]"], "seeds is empty"),
    ],
)
def test_bad_options_name_the_option(argv: list[str], message: str) -> None:
    with pytest.raises(SystemExit, match=message):
        parse_options(argv)


def test_cluster_launcher_runs_each_row_as_a_one_job_multirun(specs: dict[str, TableSpec], tmp_path: Path) -> None:
    opts = parse_options(["hydra_launcher=submitit_slurm", f"runs_dir={tmp_path}", "tables=[balance]"])
    todo, done = plan(specs, opts)
    assert done == [] and len(todo) == 4  # lambda 0.2, 0.5, 1.0 and Table 2's SAME run (lambda = 0.8)
    job = todo[0]
    assert job.command[2:4] == ["samenav.train", "-m"]
    assert job.overrides[-4:] == output_overrides(job.path, "submitit_slurm")
    assert "hydra.sweeper.params=null" in job.overrides  # only this row, not the experiment's whole sweep
    assert f"hydra.sweep.dir={job.path}" in job.overrides and not any("hydra.run.dir" in o for o in job.overrides)
    with pytest.raises(SystemExit, match="not run rows"):
        plan(specs, parse_options(["only=[balance/lambda_0_8]", "tables=[balance]"]))


def test_inprocess_launcher_composes_the_row_like_the_cli(specs, tmp_path: Path, monkeypatch) -> None:
    """launcher=inprocess hands the trainer the config the CLI would build; a crash is a failed row, not a lost sweep.

    The trainer is replaced by a probe (real training is covered by test_reproduce_smoke.py)."""
    import json

    import samenav.train.run as train_run
    from samenav.tables.reproduce import reproduce

    seen, starts = [], []

    def probe(cfg):
        seen.append((cfg.moe.balance_coef, Path(cfg.paths.output_dir), cfg.moe.routing, cfg.model.hidden_size))
        starts.append(cfg.init_from)
        if cfg.moe.balance_coef == 0.5:
            raise RuntimeError("loss is NaN at step 3")
        out = Path(cfg.paths.output_dir)
        (out / "metrics.json").write_text(json.dumps({"val_unseen/r2r/sr": 1.0, "run": {"status": "done"}}))
        return {}

    monkeypatch.setattr(train_run, "train", probe)
    start = tmp_path / "policy.pt"  # the rows' pretrained initialisation (the probe never loads it)
    start.write_bytes(b"")
    opts = parse_options(["launcher=inprocess", "tables=[balance]", "only=[balance/lambda_0_2,balance/lambda_0_5]",
                          f"runs_dir={tmp_path / 'runs'}", f"results_dir={tmp_path / 'results'}",
                          f"pretrained={start}"])  # fmt: skip
    summary = reproduce(opts, log=lambda _: None)
    run_dir = tmp_path / "runs" / "smoke" / "balance" / "lambda_0_2" / "seed0"
    assert seen[0] == (0.2, run_dir, "multi", 64)  # the row's override, its run folder, +experiment=balance, smoke
    assert [s[0] for s in seen] == [0.2, 0.5]
    assert starts == [str(start.resolve())] * 2  # `init: pretrained`: the sweep's checkpoint
    assert [r["status"] for r in summary.ran] == ["done", "failed"]
    assert "loss is NaN at step 3" in summary.ran[1]["reason"]
    rows = {r.row.id: r.status for r in summary.tables[0].rows}
    assert rows == {"lambda_0_2": "done", "lambda_0_5": "failed", "lambda_0_8": "missing", "lambda_1_0": "missing"}


def test_plan_reuses_finished_runs_and_resumes_killed_ones(specs, write_run, tmp_path: Path) -> None:
    write_run("balance", "lambda_0_2", 0, {"val_unseen/r2r/sr": 1.0})  # finished
    killed = write_run("balance", "lambda_0_5", 0, {}, run={"status": "running"})  # killed after a checkpoint
    (killed / "checkpoints").mkdir()
    (killed / "checkpoints" / "last.ckpt").write_bytes(b"")
    write_run("balance", "lambda_1_0", 0, record={"status": "failed", "reason": "boom"})  # failed: tried again
    opts = parse_options(["tables=[balance]", f"runs_dir={tmp_path / 'runs'}"])
    todo, done = plan(specs, opts)
    assert [j.row.id for j in done] == ["lambda_0_2"]
    assert {j.row.id: "ckpt_path=last" in j.overrides for j in todo} == {
        "lambda_0_5": True, "same": False, "lambda_1_0": False
    }  # fmt: skip
    forced, reused = plan(specs, parse_options(["tables=[balance]", f"runs_dir={tmp_path / 'runs'}", "force=true"]))
    assert reused == [] and not any("ckpt_path=last" in o for j in forced for o in j.overrides)


@pytest.mark.parametrize("jobs", [1, 2])
def test_stopping_reproduce_stops_its_training_jobs(tmp_path: Path, jobs: int) -> None:
    """SIGTERM (a scheduler, `kill`) ends the running training processes too, instead of leaving them orphaned."""
    import os
    import signal
    import subprocess
    import sys
    import time

    (tmp_path / "sleeper.py").write_text(
        "import os, pathlib, time\n"
        f"pathlib.Path({str(tmp_path)!r}, f'child-{{os.getpid()}}.pid').write_text('')\n"
        "time.sleep(120)\n"
    )
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    (tmp_path / "policy.pt").write_bytes(b"")  # the rows' pretrained initialisation (never loaded by the sleeper)
    cmd = [sys.executable, "-m", "samenav.tables.reproduce", "train_module=sleeper", "tables=[balance]",
           f"jobs={jobs}", f"runs_dir={tmp_path / 'runs'}", f"results_dir={tmp_path / 'results'}",
           f"pretrained={tmp_path / 'policy.pt'}"]  # fmt: skip
    parent = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 90
    while len(list(tmp_path.glob("child-*.pid"))) < jobs and time.time() < deadline:
        time.sleep(0.2)
    children = [int(p.stem.split("-")[1]) for p in tmp_path.glob("child-*.pid")]
    assert len(children) == jobs, "the jobs never started"
    parent.send_signal(signal.SIGTERM)
    assert parent.wait(timeout=60) == 128 + signal.SIGTERM
    for child in children:
        with pytest.raises(ProcessLookupError):
            os.kill(child, 0)  # gone, and reaped


def test_tables_are_listed_in_the_papers_order(specs: dict[str, TableSpec]) -> None:
    order = paper_order(specs)
    numbers = [int(specs[t].title.split(":")[0].split()[1]) for t in order if specs[t].title.startswith("Table ")]
    assert sorted(order) == sorted(specs) and numbers == sorted(numbers) and numbers[0] == 1
    assert not specs[order[-1]].title.startswith("Table ")  # the supplementary table comes last
