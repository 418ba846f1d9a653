"""Killed and resumed runs continue exactly; a non-finite loss stops the run, naming step and task, and keeps the
last good checkpoint."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import samenav.agent.rollout as rollout_module
from samenav.train.errors import NonFiniteLossError
from samenav.train.results import read_metrics
from samenav.train.run import train

SCHEDULE = ["trainer.val_check_interval=2", "callbacks.last.every_n_train_steps=2", "seed=5"]
DECAY = ["optim.schedule.name=cosine", "optim.schedule.warmup_steps=1"]  # the scheduler state resumes too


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
