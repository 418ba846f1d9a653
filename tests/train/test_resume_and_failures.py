"""Killed and resumed runs continue exactly; a non-finite loss, gradient or probability stops the run (exit 3),
naming step, task and instructions, and keeps the last good checkpoint; SIGTERM saves and exits 143; the run
folder is locked, a finished run is kept, failed checkpoint writes fail the run, logs append. The kills at every
moment are in test_faults.py."""

from __future__ import annotations

import csv
import dataclasses
import errno
import math
import os
import signal
import subprocess
import sys

import lightning as L
import pytest
import torch

import samenav.agent.rollout as rollout_module
import samenav.train.run as run_module
from samenav.errors import (
    DivergenceError,
    NonFiniteGradientError,
    NonFiniteLossError,
    NonFiniteProbabilityError,
    RunFolderError,
)
from samenav.train.callbacks import CSVLogger
from samenav.train.checkpoints import AtomicCheckpointIO, non_finite_tensors
from samenav.train.lock import RunLock
from samenav.train.results import read_metrics
from samenav.train.run import train

SCHEDULE = ["trainer.val_check_interval=2", "callbacks.last.every_n_train_steps=2", "seed=5"]
DECAY = ["lr_schedule.name=cosine", "lr_schedule.warmup_steps=1"]  # the scheduler state resumes too


def scores(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "run"}


def policy_weights(path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=False)["state_dict"]


@pytest.fixture
def nan_at_step(monkeypatch):
    """Make the training loss NaN from global step ``n`` on (one joint teacher + sample rollout per DAgger step)."""

    def install(n: int) -> None:
        real = rollout_module.rollout
        calls = {"train": 0}

        def rollout(*args, **kwargs):
            out = real(*args, **kwargs)
            if kwargs.get("mode") == "argmax":
                return out
            calls["train"] += 1
            if calls["train"] - 1 >= n:
                out = dataclasses.replace(out, nav_losses=out.nav_losses * math.nan)
            return out

        monkeypatch.setattr(rollout_module, "rollout", rollout)

    return install


def test_nan_stops_the_run_and_resume_matches_an_uninterrupted_run(train_cfg, tmp_path, nan_at_step, monkeypatch):
    whole = train(train_cfg(tmp_path / "whole", "trainer.max_steps=4", *SCHEDULE, *DECAY))
    assert whole["run"]["global_step"] == 4

    # the same run dies at step 3: the error names the step and the task, the step-2 checkpoint survives
    broken = tmp_path / "broken"
    nan_at_step(3)
    with pytest.raises(NonFiniteLossError, match=r"global step 3, task '\w+'") as err:
        train(train_cfg(broken, "trainer.max_steps=4", *SCHEDULE, *DECAY))
    assert err.value.step == 3
    last = torch.load(broken / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["global_step"] == 2
    assert all(torch.isfinite(v).all() for v in last["state_dict"].values() if v.is_floating_point())
    failed = read_metrics(broken / "metrics.json")["run"]
    assert failed["status"] == "failed" and "global step 3" in failed["error"]

    # `ckpt_path=last` in the same run folder continues from step 2 and ends where the uninterrupted run ended
    monkeypatch.undo()
    resumed = train(train_cfg(broken, "trainer.max_steps=4", *SCHEDULE, *DECAY, "ckpt_path=last"))
    assert resumed["run"]["status"] == "done" and resumed["run"]["resumed_from"].endswith("last.ckpt")
    assert scores(resumed) == scores(whole)
    a, b = policy_weights(tmp_path / "whole/checkpoints/last.ckpt"), policy_weights(broken / "checkpoints/last.ckpt")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_finished_run_extended_with_ckpt_path_last_equals_the_longer_run(train_cfg, tmp_path):
    longer = train(train_cfg(tmp_path / "long", "trainer.max_steps=4", *SCHEDULE, "evaluate=false"))
    short = tmp_path / "short"
    train(train_cfg(short, "trainer.max_steps=2", *SCHEDULE, "evaluate=false"))
    extended = train(train_cfg(short, "trainer.max_steps=4", *SCHEDULE, "evaluate=false", "ckpt_path=last"))
    assert extended["run"]["global_step"] == longer["run"]["global_step"] == 4
    a, b = policy_weights(tmp_path / "long/checkpoints/last.ckpt"), policy_weights(short / "checkpoints/last.ckpt")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_ckpt_path_last_without_a_checkpoint_starts_fresh(train_cfg, tmp_path):
    metrics = train(train_cfg(tmp_path / "fresh", "trainer.max_steps=1", "ckpt_path=last", "evaluate=false"))
    assert metrics["run"]["global_step"] == 1 and "resumed_from" not in metrics["run"]


# -- divergence: exit 3, the step, task and instructions named, the last finite checkpoint kept ----------------
def test_exploding_weights_stop_at_the_step_that_sees_them(train_cfg, tmp_path):
    """lr=1e6: step 0's update explodes the weights; step 1's action probabilities are NaN. The run stops there
    (not inside torch.multinomial) naming the step, task and instructions, and writes no checkpoint of them."""
    out = tmp_path / "lr"
    with pytest.raises(NonFiniteProbabilityError, match=r"action probabilities at global step 1, task '\w+', "
                                                         r"instructions \[\w+") as err:  # fmt: skip
        train(train_cfg(out, "optim.lr=1e6", "trainer.max_steps=4", "evaluate=false"))
    assert err.value.exit_code == 3 and err.value.step == 1 and err.value.instr_ids
    assert not (out / "checkpoints" / "last.ckpt").exists()  # the only state after step 0 is the exploded one
    assert read_metrics(out / "metrics.json")["run"]["status"] == "failed"


class InfGradientAt(L.Callback):
    """Make one gradient infinite at a chosen step (an overflow in backward)."""

    def __init__(self, step: int) -> None:
        self.step = step

    def on_after_backward(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.global_step == self.step:
            next(p for p in pl_module.parameters() if p.grad is not None).grad.view(-1)[0] = math.inf


def test_an_infinite_gradient_stops_before_the_optimizer_step(train_cfg, tmp_path, monkeypatch):
    out = tmp_path / "grad"
    real = run_module._instantiate_all
    monkeypatch.setattr(run_module, "_instantiate_all", lambda node, key: [*real(node, key), InfGradientAt(3)]
                        if key == "callbacks" else real(node, key))  # fmt: skip
    with pytest.raises(NonFiniteGradientError, match=r"gradient at global step 3, task '\w+', instructions"):
        train(train_cfg(out, "trainer.max_steps=4", *SCHEDULE, "evaluate=false"))
    last = torch.load(out / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["global_step"] == 2 and not non_finite_tensors(last["state_dict"])


def test_weights_with_nan_are_never_written(tmp_path):
    good = tmp_path / "last.ckpt"
    io = AtomicCheckpointIO()
    io.save_checkpoint({"global_step": 2, "state_dict": {"w": torch.ones(3)}}, good)
    with pytest.raises(DivergenceError, match=r"non-finite weights \(w\) at global step 3"):
        io.save_checkpoint({"global_step": 3, "state_dict": {"w": torch.tensor([1.0, math.nan])}}, good)
    assert torch.load(good, weights_only=False)["global_step"] == 2
    assert [p.name for p in tmp_path.iterdir()] == ["last.ckpt"]


# -- SIGTERM: last.ckpt saved, exit 143, resumable ------------------------------------------------------------
class SigtermAt(L.Callback):
    def __init__(self, step: int) -> None:
        self.step = step

    def on_before_backward(self, trainer: L.Trainer, pl_module: L.LightningModule, loss: torch.Tensor) -> None:
        if trainer.global_step + 1 == self.step:
            os.kill(os.getpid(), signal.SIGTERM)  # Lightning's handler: finish the step, then stop


def test_sigterm_saves_last_ckpt_and_exits_non_zero(train_cfg, tmp_path, monkeypatch):
    out = tmp_path / "term"
    real = run_module._instantiate_all
    monkeypatch.setattr(run_module, "_instantiate_all", lambda node, key: [*real(node, key), SigtermAt(3)]
                        if key == "callbacks" else real(node, key))  # fmt: skip
    assert run_module.main(train_cfg(out, "trainer.max_steps=4", *SCHEDULE, "evaluate=false")) == 143
    assert torch.load(out / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 3
    assert read_metrics(out / "metrics.json")["run"]["status"] == "interrupted"


# -- checkpoints that cannot be written fail the run -----------------------------------------------------------
def test_an_unwritable_checkpoint_folder_is_refused_before_anything_is_written(train_cfg, tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    (out / "checkpoints").write_text("a file where the checkpoint folder goes")
    with pytest.raises(RunFolderError, match=r"cannot write into .*checkpoints"):
        train(train_cfg(out, "trainer.max_steps=2"))
    assert sorted(p.name for p in out.iterdir()) == [".lock", "checkpoints"]  # the lock comes first


def test_a_failed_checkpoint_write_fails_the_run(train_cfg, tmp_path, monkeypatch):
    import samenav.train.checkpoints as checkpoints

    def full_disk(path, write):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(checkpoints, "write_atomically", full_disk)
    out = tmp_path / "full"
    assert run_module.main(train_cfg(out, "trainer.max_steps=4", *SCHEDULE, "evaluate=false")) == 1
    run = read_metrics(out / "metrics.json")["run"]
    assert run["status"] == "failed" and "cannot write checkpoint" in run["error"] and "No space left" in run["error"]


# -- the run folder: locked while used, a finished run kept, ckpt_path=last needs the folder --------------------
def test_a_second_run_into_a_folder_in_use_is_refused_with_the_holders_pid(train_cfg, tmp_path):
    out = tmp_path / "busy"
    with RunLock(out), pytest.raises(RunFolderError, match=rf"in use by another run \(pid {os.getpid()}\)"):
        train(train_cfg(out, "trainer.max_steps=1"))
    assert sorted(p.name for p in out.iterdir()) == [".lock"]  # nothing of the refused run


def test_relaunching_into_a_finished_run_is_refused_unless_overwrite(train_cfg, tmp_path):
    out = tmp_path / "done"
    first = train(train_cfg(out, "trainer.max_steps=1", "evaluate=false"))
    records = {name: (out / name).read_bytes() for name in ("metrics.json", "config.json")}
    with pytest.raises(RunFolderError, match="holds a finished run"):
        train(train_cfg(out, "trainer.max_steps=1", "evaluate=false", "seed=9"))
    assert {name: (out / name).read_bytes() for name in records} == records
    again = train(train_cfg(out, "trainer.max_steps=1", "evaluate=false", "seed=9", "overwrite=true"))
    assert again["run"]["seed"] == 9 and first["run"]["seed"] != 9


def test_ckpt_path_last_without_a_run_folder_is_an_error(tmp_path, fast_overrides):
    proc = subprocess.run([sys.executable, "-m", "samenav.train", *fast_overrides, "ckpt_path=last"],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "ckpt_path=last resumes the run folder named by hydra.run.dir" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not list(tmp_path.rglob("metrics.json")) and not list(tmp_path.rglob("*.ckpt"))


# -- logs append across resumes ----------------------------------------------------------------------------------
def test_the_csv_log_appends_across_restarts_and_survives_a_torn_row(tmp_path):
    first = CSVLogger(tmp_path)
    first.log_metrics({"train/loss": 1.0}, step=0)
    first.save()
    with open(first.metrics_file, "a") as f:
        f.write("1,0.5")  # a row torn by a kill (no newline)
    second = CSVLogger(tmp_path)
    second.log_metrics({"train/loss": 0.25}, step=1)
    second.log_metrics({"val_unseen/score": 7.0}, step=1)  # a new column: the file is rewritten, rows kept
    second.save()
    with open(second.metrics_file, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["step"], r["train/loss"], r["val_unseen/score"]) for r in rows] == [
        ("0", "1.0", ""), ("1", "0.25", ""), ("1", "", "7.0")]
    assert [p.name for p in first.metrics_file.parent.iterdir()] == ["metrics.csv"]
