"""Progress that tells the truth: the bar's budget (steps or time), progress.json, a sweep's rows and ETA."""

from __future__ import annotations

import json
import time
from datetime import timedelta
from pathlib import Path
from types import SimpleNamespace

from lightning.pytorch.callbacks import Timer

from samenav.report.progress import BudgetProgressBar, SweepProgress, describe_progress, read_progress


def fake_trainer(step: int, max_steps: int, callbacks: list) -> SimpleNamespace:
    return SimpleNamespace(global_step=step, max_steps=max_steps, callbacks=callbacks, is_global_zero=True)


def test_the_budget_is_steps_or_time_with_time_left() -> None:
    bar = BudgetProgressBar()
    info = bar.budget(fake_trainer(120, 1800, []))
    assert (info["kind"], info["step"], info["max_steps"]) == ("steps", 120, 1800)
    timer = Timer(duration=timedelta(minutes=28))
    info = bar.budget(fake_trainer(5, 100000, [timer]))
    assert info["kind"] == "time" and info["total_s"] == 28 * 60 and 0 < info["eta_s"] <= 28 * 60


def test_the_finished_run_wrote_its_progress(finished_run: Path) -> None:
    info = read_progress(finished_run)
    assert info is not None and info["kind"] == "steps" and info["finished"]
    assert (info["step"], info["max_steps"]) == (2, 2)
    assert describe_progress(info) == "step 2/2, training done, evaluating"


def test_sweep_progress_counts_rows_and_estimates_from_the_rows_done(tmp_path: Path) -> None:
    sweep = SweepProgress(total=5, parallel=2)
    assert sweep.summary() == "rows done 0/5"
    running = tmp_path / "row"
    running.mkdir()
    sweep.start("t/a/seed0", running)
    assert "t/a/seed0: starting (no progress.json yet)" in sweep.status()
    (running / "progress.json").write_text(json.dumps({"kind": "steps", "step": 40, "max_steps": 100, "eta_s": 90}))
    assert "t/a/seed0: step 40/100, 1m 30s left" in sweep.status()
    sweep.finish("t/a/seed0", 100.0)
    sweep.finish("t/b/seed0", 200.0)
    assert sweep.done == 2 and sweep.eta_s() == 150.0 * 2  # 3 rows left, 2 at a time: 2 rounds of the mean
    assert sweep.summary() == "rows done 2/5, ETA 5m 00s"


def test_reproduce_logs_rows_done_the_running_rows_progress_and_an_eta(tmp_path: Path, monkeypatch) -> None:
    from samenav.tables import reproduce

    def fake_run(job: SimpleNamespace, timeout_s: float | None) -> dict:
        job.path.mkdir(parents=True, exist_ok=True)
        (job.path / "progress.json").write_text(json.dumps({"kind": "steps", "step": 5, "max_steps": 10,
                                                            "eta_s": 30}))  # fmt: skip
        time.sleep(0.4)
        return {"status": "done", "wall_time_s": 0.4}

    monkeypatch.setattr(reproduce, "run_subprocess", fake_run)
    monkeypatch.setattr(reproduce, "PROGRESS_EVERY_S", 0.1)
    jobs = [SimpleNamespace(name=f"t/{r}/seed0", path=tmp_path / r, overrides=("seed=0",)) for r in ("a", "b")]
    lines: list[str] = []
    opts = SimpleNamespace(launcher="subprocess", jobs=1, timeout_s=None)
    records = reproduce.run_jobs(jobs, opts, log=lines.append)  # type: ignore[arg-type]
    assert [r["status"] for r in records] == ["done", "done"]
    assert any(ln.startswith("[1/2] t/a/seed0: done in") and ln.endswith("; rows done 1/2, ETA 0.4 s")
               for ln in lines), lines  # fmt: skip
    assert any(ln.endswith("; rows done 2/2, ETA 0.0 s") for ln in lines), lines
    assert any("rows done 0/2; running t/a/seed0: step 5/10, 30.0 s left" in ln for ln in lines), lines
