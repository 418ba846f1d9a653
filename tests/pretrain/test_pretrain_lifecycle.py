"""Pretraining lives in its run folder as training does (samenav.train.run.run_in_folder): the run record with its
provenance in metrics.json, .hydra/ written by the run, and a relaunch into a finished or locked folder refused
with every file left as it was."""

from __future__ import annotations

from pathlib import Path

import pytest

from samenav.errors import RunFolderError
from samenav.pretrain.run import pretrain
from samenav.train.lock import LOCK_FILE, RunLock
from samenav.train.results import read_metrics


def folder_bytes(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


def test_a_pretraining_run_records_itself_as_a_training_run_does(pretrained):
    metrics = read_metrics(pretrained / "metrics.json")
    run = metrics["run"]
    assert run["status"] == "done" and run["task_name"] == "pretrain" and run["global_step"] == 2
    assert run["config_hash"] and run["code"] != "" and run["machine"]["cores"] >= 1 and run["budget"] == "steps"
    assert metrics["heldout/score"] == read_metrics(pretrained / "pretrain.json")["heldout_metrics"]["heldout/score"]
    assert (pretrained / ".hydra" / "config.yaml").is_file() and (pretrained / ".hydra" / "overrides.yaml").is_file()


@pytest.mark.parametrize("held", [False, True], ids=["finished", "locked"])
def test_pretraining_into_a_finished_or_locked_folder_is_refused_and_writes_nothing(pretrained, pretrain_cfg, held):
    lock = RunLock(pretrained) if held else None
    if lock is not None:
        lock.acquire().record_pid()
    try:
        before = folder_bytes(pretrained)
        with pytest.raises(RunFolderError, match="in use by another run" if held else "holds a finished run"):
            pretrain(pretrain_cfg(pretrained, "trainer.max_steps=2", "trainer.val_check_interval=2"))
        assert folder_bytes(pretrained) == before
    finally:
        if lock is not None:
            lock.release()
    assert (pretrained / LOCK_FILE).read_bytes() == b""  # released: no pid of a run left behind
