"""Learning-rate schedules: warmup, then constant or a decay that reaches its floor at the end of the budget
(a number of steps, or ``trainer.max_time`` with ``lr_schedule.clock=time``)."""

from __future__ import annotations

import csv
import itertools
from datetime import timedelta

import pytest
import torch
from lightning.pytorch.callbacks import Timer

import samenav.train.module as module_mod
from samenav.errors import ConfigError
from samenav.train.run import train
from samenav.train.schedule import budget_used, lr_factor, time_lr_factor


@pytest.mark.parametrize("name", ["constant", "linear", "cosine"])
def test_warmup_rises_linearly_to_the_peak(name):
    factors = [lr_factor(s, name=name, warmup_steps=4, total_steps=20) for s in range(5)]
    assert factors == pytest.approx([0.25, 0.5, 0.75, 1.0, 1.0])


def test_decays_reach_the_floor_at_the_last_step_and_stay_there():
    for name in ("linear", "cosine"):
        f = [lr_factor(s, name=name, warmup_steps=0, total_steps=10, final=0.1) for s in range(13)]
        assert f[0] == pytest.approx(1.0) and f[10] == pytest.approx(0.1) and f[12] == pytest.approx(0.1)
        assert all(a >= b for a, b in itertools.pairwise(f))  # never rises again
    assert lr_factor(5, name="linear", warmup_steps=0, total_steps=10) == pytest.approx(0.5)
    assert lr_factor(5, name="cosine", warmup_steps=0, total_steps=10) == pytest.approx(0.5)
    assert lr_factor(2, name="cosine", warmup_steps=0, total_steps=10) > lr_factor(
        2, name="linear", warmup_steps=0, total_steps=10
    )


@pytest.mark.parametrize("name", ["linear", "cosine"])
def test_decay_steps_hold_the_peak_then_decay_over_the_last_steps(name):
    f = [lr_factor(s, name=name, warmup_steps=2, total_steps=10, final=0.2, decay_steps=4) for s in range(12)]
    assert f[:2] == pytest.approx([0.5, 1.0]) and f[2:7] == pytest.approx([1.0] * 5)  # warmup, then the peak held
    assert f[7] < 1.0 and f[10] == pytest.approx(0.2) and f[11] == pytest.approx(0.2)
    assert all(a >= b for a, b in itertools.pairwise(f[1:]))
    long = [lr_factor(s, name=name, warmup_steps=2, total_steps=10, decay_steps=50) for s in range(11)]
    assert long == [lr_factor(s, name=name, warmup_steps=2, total_steps=10) for s in range(11)]  # never before warmup


def test_constant_without_warmup_is_one():
    assert {lr_factor(s, name="constant", warmup_steps=0, total_steps=5) for s in range(8)} == {1.0}


@pytest.mark.parametrize(("name", "decay_steps"), [("constant", 100), ("linear", 0), ("cosine", -5)])
def test_decay_steps_without_a_decay_are_refused(name, decay_steps):
    with pytest.raises(ValueError, match=rf"lr_schedule.decay_steps={decay_steps} needs .* got name='{name}'"):
        lr_factor(0, name=name, warmup_steps=0, total_steps=10, decay_steps=decay_steps)


def test_an_unknown_schedule_is_named():
    with pytest.raises(ValueError, match=r"lr_schedule.name: unknown schedule 'step'; valid: constant, linear"):
        lr_factor(0, name="step", warmup_steps=0, total_steps=5)


@pytest.mark.parametrize("name", ["linear", "cosine"])
def test_the_time_clock_holds_the_peak_then_decays_over_the_last_share_of_max_time(name):
    factor = [time_lr_factor(100, used, name=name, warmup_steps=10, decay_fraction=0.4, final=0.1)
              for used in (0.0, 0.3, 0.6, 0.8, 1.0, 1.3)]  # fmt: skip
    assert factor[:3] == pytest.approx([1.0, 1.0, 1.0])  # the peak until 60% of the budget is used
    assert factor[3] == pytest.approx(0.55)  # half-way through the decay, linear and cosine alike
    assert factor[4] == pytest.approx(0.1) and factor[5] == pytest.approx(0.1)  # the floor, also past the budget
    assert time_lr_factor(4, 0.9, name=name, warmup_steps=10, decay_fraction=0.4) == pytest.approx(0.5)  # warmup first


@pytest.mark.parametrize(("name", "fraction"), [("constant", 0.3), ("linear", 0.0), ("cosine", 1.5)])
def test_a_time_decay_needs_a_decaying_schedule_and_a_share_of_the_budget(name, fraction):
    with pytest.raises(ValueError, match=rf"lr_schedule.decay_fraction={fraction} needs .* got name='{name}'"):
        time_lr_factor(0, 0.0, name=name, warmup_steps=0, decay_fraction=fraction)


def test_budget_used_is_the_share_of_max_time_spent_training():
    timer = Timer(duration=timedelta(seconds=100))
    timer.load_state_dict({"time_elapsed": {"train": 25.0}})  # as a resumed run's Timer starts
    assert budget_used(timer) == pytest.approx(0.25)


TIME_DECAY = ["lr_schedule.name=linear", "lr_schedule.clock=time", "lr_schedule.decay_fraction=0.5",
              "lr_schedule.final=0.1", "trainer.max_steps=6", "trainer.val_check_interval=6"]  # fmt: skip


def test_a_run_on_the_time_clock_decays_as_its_budget_is_used(train_cfg, tmp_path, monkeypatch):
    """The rate follows the share of ``max_time`` the Timer reports (here one sixth more per step), reaching the
    floor as the budget runs out; the run itself stops at max_steps, well inside the hour."""
    calls = []
    monkeypatch.setattr(module_mod, "budget_used", lambda timer: (calls.append(timer) or len(calls)) / 6)
    train(train_cfg(tmp_path, *TIME_DECAY, "trainer.max_time=00:01:00:00", "evaluate=false"))
    assert len(calls) == 6 and all(isinstance(t, Timer) for t in calls)  # read once per step, from the Timer
    with open(next(tmp_path.rglob("metrics.csv"))) as f:
        rows = list(csv.DictReader(f))
    lrs = [float(r["train/lr"]) for r in rows if r.get("train/lr")]
    base = 1e-4  # the smoke profile's lr
    # step k trains with the rate set after step k-1, which read used = k / 6: the peak while used <= 0.5
    assert lrs == pytest.approx([base, base, base, base, base * 0.7, base * 0.4])
    state = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=False)
    assert state["optimizer_states"][0]["param_groups"][0]["lr"] == pytest.approx(base * 0.1)


@pytest.mark.parametrize(("overrides", "message"), [
    (["lr_schedule.clock=time", "lr_schedule.name=linear", "lr_schedule.decay_fraction=0.3"],
     r"lr_schedule.clock=time needs trainer.max_time"),
    (["lr_schedule.clock=time", "lr_schedule.name=linear", "trainer.max_time=00:00:10:00"],
     r"lr_schedule.clock=time needs lr_schedule.decay_fraction"),
    (["lr_schedule.clock=time", "lr_schedule.name=linear", "lr_schedule.decay_steps=3",
      "trainer.max_time=00:00:10:00"], r"lr_schedule.decay_steps counts steps; with clock=time give decay_frac"),
    (["lr_schedule.name=linear", "lr_schedule.decay_fraction=0.3"],
     r"lr_schedule.decay_fraction is a share of the time budget \(clock=time\); with clock=steps give decay_st"),
    (["lr_schedule.clock=wall"], r"lr_schedule.clock: unknown clock 'wall'; valid: steps, time"),
    (["lr_schedule.name=step"], r"lr_schedule.name: unknown schedule 'step'"),
])  # fmt: skip
def test_a_bad_schedule_is_refused_before_anything_is_written(train_cfg, tmp_path, overrides, message):
    with pytest.raises(ConfigError, match=message):
        train(train_cfg(tmp_path, *overrides))
    assert not (tmp_path / "config.json").exists() and not (tmp_path / "metrics.json").exists()
