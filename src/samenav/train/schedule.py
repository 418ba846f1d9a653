"""Learning-rate schedules: the multiplier ``LambdaLR`` applies to the optimizer's rate at every step.

The ``lr_schedule`` config node (``conf/lr_schedule/default.yaml``) is a partial of :func:`schedule_factor`; the
LightningModule completes it with what only the trainer knows (``trainer.max_steps``, the ``trainer.max_time``
Timer) and hands the result to ``LambdaLR``. Two clocks: steps (warmup, then constant, linear or cosine decay
to ``final`` x lr at ``total_steps``) and wall time (the decay spans the last ``decay_fraction`` of
``trainer.max_time``, so a budgeted run reaches its floor when the budget ends, whatever the machine).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

from lightning.pytorch.callbacks import Timer

from samenav.train.typecheck import mistyped

SCHEDULES = ("constant", "linear", "cosine")
CLOCKS = ("steps", "time")


def _check_schedule(name: str) -> None:
    if name not in SCHEDULES:
        raise ValueError(f"lr_schedule.name: unknown schedule {name!r}; valid: {', '.join(SCHEDULES)}")


def _decayed(name: str, progress: float, final: float) -> float:
    """1 at ``progress`` 0 down to ``final`` at 1 and after, linear or half-cosine."""
    progress = min(1.0, max(0.0, progress))
    shape = 1.0 - progress if name == "linear" else 0.5 * (1.0 + math.cos(math.pi * progress))
    return final + (1.0 - final) * shape


def lr_factor(step: int, *, name: str, warmup_steps: int, total_steps: int, final: float = 0.0,
              decay_steps: int | None = None) -> float:  # fmt: skip
    """Learning-rate multiplier at optimizer step ``step``: linear warmup over ``warmup_steps``, then constant,
    or a linear / cosine decay to ``final`` x lr at ``total_steps`` (a run with a fixed budget learns most when
    the rate reaches its floor as the budget ends: Li et al., "Budgeted training", ICLR 2020).

    ``decay_steps`` = N holds the peak and decays over the last N steps only (warmup-stable-decay), so a short
    run keeps its full rate for most of the budget; ``None`` decays from the end of warmup."""
    _check_schedule(name)
    if decay_steps is not None and (name == "constant" or decay_steps < 1):
        raise ValueError(f"lr_schedule.decay_steps={decay_steps} needs a positive number of steps and a decaying "
                         f"schedule (linear or cosine), got name={name!r}")  # fmt: skip
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    if name == "constant":
        return 1.0
    start = warmup_steps if decay_steps is None else max(warmup_steps, total_steps - decay_steps)
    return _decayed(name, max(0, step - start) / max(1, total_steps - start), final)


def time_lr_factor(step: int, used: float, *, name: str, warmup_steps: int, decay_fraction: float,
                   final: float = 0.0) -> float:  # fmt: skip
    """:func:`lr_factor` for a run bounded by wall time (``trainer.max_time``): ``used`` is the share of that
    budget spent so far, and the rate holds its peak until the last ``decay_fraction`` of it, then decays to
    ``final`` x lr as the budget runs out. A step budget ends its decay early on a fast machine and never reaches
    it on a slow one; a time budget ends it when the run ends, whatever the machine."""
    _check_schedule(name)
    if name == "constant" or not 0.0 < decay_fraction <= 1.0:
        raise ValueError(f"lr_schedule.decay_fraction={decay_fraction} needs a share of the time budget in "
                         f"(0, 1] and a decaying schedule (linear or cosine), got name={name!r}")  # fmt: skip
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    return _decayed(name, (used - (1.0 - decay_fraction)) / decay_fraction, final)


def schedule_factor(*, name: str = "constant", warmup_steps: int | None = 0, total_steps: int | None = None,
                    decay_steps: int | None = None, clock: str = "steps", decay_fraction: float | None = None,
                    final: float = 0.0, max_steps: int | None = None, timer: Timer | None = None,
                    used: Callable[[], float] = lambda: 0.0) -> Callable[[int], float] | None:  # fmt: skip
    """The ``LambdaLR`` multiplier of the ``lr_schedule`` settings (``None``: a constant rate, no scheduler), or a
    ValueError naming the key. ``max_steps`` / ``timer`` are the trainer's budgets; ``used`` reads the share of
    ``trainer.max_time`` spent (``clock: time``)."""
    warmup, final = int(warmup_steps or 0), float(final)
    if clock not in CLOCKS:
        raise ValueError(f"lr_schedule.clock: unknown clock {clock!r}; valid: {', '.join(CLOCKS)}")
    if clock == "time":
        if decay_steps is not None:
            raise ValueError("lr_schedule.decay_steps counts steps; with clock=time give decay_fraction "
                             "(a share of trainer.max_time)")  # fmt: skip
        if timer is None:
            raise ValueError("lr_schedule.clock=time needs trainer.max_time: the decay ends with that budget")
        if decay_fraction is None:
            raise ValueError("lr_schedule.clock=time needs lr_schedule.decay_fraction (the last share of "
                             "trainer.max_time over which the rate decays)")  # fmt: skip
        timed = functools.partial(time_lr_factor, name=name, warmup_steps=warmup,
                                  decay_fraction=float(decay_fraction), final=final)  # fmt: skip
        timed(0, 0.0)  # a bad name or fraction fails here, before the first step
        return lambda step: timed(step, used())
    if decay_fraction is not None:
        raise ValueError("lr_schedule.decay_fraction is a share of the time budget (clock=time); "
                         "with clock=steps give decay_steps")  # fmt: skip
    decay = None if decay_steps is None else int(decay_steps)
    if name == "constant" and not warmup and decay is None:
        return None
    total = total_steps or max_steps
    if not total or total < 0:
        raise ValueError("lr_schedule needs lr_schedule.total_steps or a positive trainer.max_steps")
    stepped = functools.partial(lr_factor, name=name, warmup_steps=warmup, total_steps=int(total), final=final,
                                decay_steps=decay)  # fmt: skip
    stepped(0)
    return stepped


def check_optimization(optim: Any, lr_schedule: Any, trainer: Any) -> None:
    """Build the ``optim`` and ``lr_schedule`` nodes against the trainer's budgets now (the optimizer over a
    stand-in parameter), so a bad key or value stops the run before anything is written, as a ValueError that
    names the node; ``configure_optimizers`` builds them again, for real, inside ``fit``."""
    import torch
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    for key, node in (("optim", optim), ("lr_schedule", lr_schedule)):
        if node is None and key == "lr_schedule":
            continue
        try:
            built = instantiate(node)
            if key == "optim":
                built([torch.nn.Parameter(torch.zeros(1))])
            else:
                built(max_steps=trainer.max_steps, timer=timer_of(trainer))
        except (InstantiationException, TypeError, ValueError) as err:
            if wrong := mistyped(node, key):  # a value of the wrong type: name its key
                raise ValueError(wrong) from None
            cause = err.__cause__ if isinstance(err, InstantiationException) and err.__cause__ is not None else err
            raise ValueError(str(cause) if str(cause).startswith(key) else f"{key}: {cause}") from None


def timer_of(trainer: Any) -> Timer | None:
    """The Timer callback Lightning adds for ``trainer.max_time`` (None without a time budget)."""
    return next((c for c in trainer.callbacks if isinstance(c, Timer)), None)


def budget_used(timer: Timer) -> float:
    """The share of the Timer's budget (``trainer.max_time``) spent in training so far, validation included."""
    elapsed, remaining = timer.time_elapsed("train"), timer.time_remaining("train")
    return elapsed / max(elapsed + remaining, 1e-9)


__all__ = ["CLOCKS", "SCHEDULES", "budget_used", "check_optimization", "lr_factor", "schedule_factor", "time_lr_factor",
           "timer_of"]
