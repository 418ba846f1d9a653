"""Learning-rate schedules: warmup, then constant or a decay that reaches its floor at the end of the budget."""

from __future__ import annotations

import itertools

import pytest

from samenav.train.module import lr_factor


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
    with pytest.raises(ValueError, match=rf"optim.schedule.decay_steps={decay_steps} needs .* got name='{name}'"):
        lr_factor(0, name=name, warmup_steps=0, total_steps=10, decay_steps=decay_steps)


def test_an_unknown_schedule_is_named():
    with pytest.raises(ValueError, match=r"optim.schedule.name: unknown schedule 'step'; valid: constant, linear"):
        lr_factor(0, name="step", warmup_steps=0, total_steps=5)
