"""Fault injection: a run killed at any moment resumes with ``ckpt_path=last`` to the final metrics of an
uninterrupted run, and loses no record on the way.

Each case runs ``python -m samenav.train`` in a subprocess (``fault_run.py``) on the issue's schedule: 8 steps,
validation every 4, ``last.ckpt`` every 2 -- so steps 4 and 8 both validate and save ``last.ckpt``, the
coincidence the shipped profiles have (quick 250 / 50, full 1000 / 500). The process kills itself (SIGKILL, or
SIGTERM) at the moment named, then a second process resumes the same folder. One uninterrupted reference run is
shared by every case.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from samenav.train.results import read_metrics

pytestmark = pytest.mark.slow

SCRIPT = Path(__file__).with_name("fault_run.py")
SCHEDULE = ["trainer.max_steps=8", "trainer.val_check_interval=4", "callbacks.last.every_n_train_steps=2", "seed=1"]
SIGKILLED, SIGTERM_EXIT = -9, 143


def launch(run_dir: Path, overrides: list[str], moment: str = "none", step: int = 0, *extra: str,
           tmpdir: Path | None = None) -> subprocess.CompletedProcess[str]:  # fmt: skip
    env = {**os.environ, "TMPDIR": str(tmpdir or run_dir.parent)}
    return subprocess.run(
        [sys.executable, str(SCRIPT), moment, str(step), *overrides, *SCHEDULE, f"hydra.run.dir={run_dir}", *extra],
        capture_output=True, text=True, timeout=900, cwd=run_dir.parent, env=env,
    )  # fmt: skip


def scores(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "run"}


def logged_steps(run_dir: Path) -> list[int]:
    with open(run_dir / "csv" / "metrics.csv", newline="") as f:
        return [int(r["step"]) for r in csv.DictReader(f) if r.get("train/loss")]


def folder_bytes(run: Path) -> dict[str, bytes]:
    """Every file under ``run`` (dot files and ``.hydra/`` included) and its bytes."""
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference_run(fast_overrides: list[str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("faults") / "reference"
    proc = launch(run, fast_overrides)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run


@pytest.fixture(scope="module")
def reference(reference_run: Path) -> dict:
    metrics = read_metrics(reference_run / "metrics.json")
    assert metrics["run"]["status"] == "done" and metrics["run"]["global_step"] == 8
    return metrics


# (moment, step it hits, exit status of the killed run, step of the last.ckpt it leaves)
CASES = [
    ("train_step", 3, SIGKILLED, 2),
    ("validation", 4, SIGKILLED, 2),  # the validation of a last.ckpt step: it must run again on resume
    ("validation", 8, SIGKILLED, 6),
    ("checkpoint_write", 6, SIGKILLED, 4),  # resumes from the checkpoint written after step 4's validation
    ("best_write", 4, SIGKILLED, 2),
    ("final_eval", 0, SIGKILLED, 8),
    ("sigterm_step", 3, SIGTERM_EXIT, 3),
    ("sigterm_validation", 4, SIGTERM_EXIT, 2),  # Lightning stops the validation half done: it must run again
    ("sigterm_final_eval", 0, -15, 8),  # after fit the default handler is back: the process ends at once
]


@pytest.mark.parametrize(("moment", "step", "status", "left"), CASES, ids=[f"{m}-{s}" for m, s, _, _ in CASES])
def test_a_killed_run_resumes_to_the_uninterrupted_metrics(reference, fast_overrides, tmp_path, moment, step,
                                                           status, left):  # fmt: skip
    run, tmpdir = tmp_path / "run", tmp_path / "tmpdir"
    tmpdir.mkdir()
    killed = launch(run, fast_overrides, moment, step, tmpdir=tmpdir)
    assert killed.returncode == status, killed.stderr[-3000:]
    if status == SIGTERM_EXIT:  # one line naming how to resume, no traceback
        assert killed.stderr.count("terminated (SIGTERM); resume with ckpt_path=last") == 1  # the console: once
        assert "terminated (SIGTERM); resume with ckpt_path=last" in (run / "train.log").read_text()  # the log too
        assert "Traceback" not in killed.stderr
        assert read_metrics(run / "metrics.json")["run"]["status"] == "interrupted"
    # nothing truncated under a final name, nothing left in $TMPDIR
    for ckpt in (run / "checkpoints").glob("*.ckpt"):
        torch.load(ckpt, weights_only=False, map_location="cpu")
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == left
    assert not [p for p in tmpdir.rglob("*") if p.is_file() and not p.relative_to(tmpdir).parts[0].startswith(
        "torchinductor_")]  # torch's compile cache only (Lightning's own writer copied checkpoints through here)
    before = logged_steps(run)

    resumed = launch(run, fast_overrides, "none", 0, "ckpt_path=last")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    metrics = read_metrics(run / "metrics.json")
    assert metrics["run"]["status"] == "done" and metrics["run"]["resumed_from"].endswith("last.ckpt")
    assert scores(metrics) == scores(reference)
    assert not list(run.rglob(".*.tmp"))  # the killed write's temporary file is gone
    after = logged_steps(run)
    assert after[: len(before)] == before and set(after) >= set(range(8))  # the log grew, nothing was deleted


@pytest.mark.parametrize("held", [False, True], ids=["finished", "locked"])
def test_a_refused_relaunch_leaves_every_file_of_the_folder_as_it_was(reference_run, fast_overrides, held):
    import yaml

    from samenav.train.lock import RunLock

    # .hydra/ is written by the run once it may use its folder, with what Hydra would have written there
    assert yaml.safe_load((reference_run / ".hydra" / "overrides.yaml").read_text()) == [*fast_overrides, *SCHEDULE]
    assert (reference_run / ".hydra" / "config.yaml").is_file() and (reference_run / ".hydra" / "hydra.yaml").is_file()
    assert "metrics written to" in (reference_run / "train.log").read_text()
    lock = RunLock(reference_run) if held else None
    if lock is not None:
        lock.acquire().record_pid()
    try:
        before = folder_bytes(reference_run)
        proc = launch(reference_run, fast_overrides)  # the same command again
        after = folder_bytes(reference_run)
    finally:
        if lock is not None:
            lock.release()
    assert proc.returncode == 2, proc.stderr[-3000:]
    why = f"is in use by another run (pid {os.getpid()})" if held else "holds a finished run"
    assert f"error: run folder {reference_run} {why}" in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stderr.count(why) == 1, proc.stderr[-3000:]  # said once, as the error: line
    assert after.keys() == before.keys()
    assert [name for name in before if after[name] != before[name]] == []  # .hydra/*, train.log, .lock included
