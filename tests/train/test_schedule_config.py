"""The optimizer and the learning-rate schedule come from config (``conf/optim``, ``conf/lr_schedule``): the module
only instantiates them, training and pretraining alike, and a bad node is refused before anything is written."""

from __future__ import annotations

import csv
from types import SimpleNamespace

import pytest
import torch
from hydra.utils import instantiate

from samenav.errors import ConfigError
from samenav.train.module import NavLightningModule
from samenav.train.run import train
from samenav.train.schedule import check_optimization

LINEAR_WARMUP = ["lr_schedule.name=linear", "lr_schedule.warmup_steps=2", "trainer.max_steps=6"]
# lr 1e-4 (the smoke profile): warmup 1/2, 2/2, then linear from step 2 to 0 at step 6
EXPECTED = [0.5e-4, 1e-4, 1e-4, 0.75e-4, 0.5e-4, 0.25e-4]


def _module(cfg) -> NavLightningModule:  # type: ignore[no-untyped-def]
    module = NavLightningModule(model=cfg.model, moe=cfg.moe, algo=cfg.algo, optim=cfg.optim, tasks=cfg.task,
                                lr_schedule=cfg.lr_schedule)  # fmt: skip
    module.trainer = SimpleNamespace(max_steps=int(cfg.trainer.max_steps), callbacks=[])  # type: ignore[assignment]
    return module


def test_configure_optimizers_instantiates_the_nodes_and_steps_linear_warmup_exactly(train_cfg, tmp_path):
    cfg = train_cfg(tmp_path, *LINEAR_WARMUP, "optim.weight_decay=0.05")
    out = _module(cfg).configure_optimizers()
    optimizer, scheduler = out["optimizer"], out["lr_scheduler"]["scheduler"]
    assert type(optimizer) is torch.optim.AdamW and out["lr_scheduler"]["interval"] == "step"
    group = optimizer.param_groups[0]
    assert (group["weight_decay"], tuple(group["betas"])) == (0.05, (0.9, 0.999))
    lrs = []
    for _ in range(6):
        lrs.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert lrs == pytest.approx(EXPECTED, rel=1e-12)


def test_a_constant_rate_has_no_scheduler_and_another_optimizer_is_one_override(train_cfg, tmp_path):
    assert isinstance(_module(train_cfg(tmp_path)).configure_optimizers(), torch.optim.AdamW)
    sgd = _module(train_cfg(tmp_path, "optim._target_=torch.optim.SGD", "~optim.betas")).configure_optimizers()
    assert type(sgd) is torch.optim.SGD and sgd.param_groups[0]["lr"] == pytest.approx(1e-4)


def test_the_logged_rate_of_a_real_run_follows_the_schedule_step_by_step(train_cfg, tmp_path):
    train(train_cfg(tmp_path, *LINEAR_WARMUP, "trainer.val_check_interval=6", "evaluate=false"))
    with open(next(tmp_path.rglob("metrics.csv"))) as f:
        lrs = [float(r["train/lr"]) for r in csv.DictReader(f) if r.get("train/lr")]
    assert lrs == pytest.approx(EXPECTED, rel=1e-6)  # logged as float32


def test_pretraining_uses_the_same_nodes():
    from samenav.pretrain.config import compose_pretrain_config

    cfg = compose_pretrain_config(["profile=smoke"])
    assert cfg.optim._target_ == "torch.optim.AdamW" and list(cfg.optim.betas) == [0.9, 0.98]
    assert instantiate(cfg.lr_schedule)(max_steps=10) is None  # the smoke profile: a constant rate
    quick = compose_pretrain_config(["profile=quick"])
    assert instantiate(quick.lr_schedule)(max_steps=100)(99) == pytest.approx(0.05 + 0.95 * 1 / 50)


@pytest.mark.parametrize(("overrides", "message"), [
    (["+lr_schedule.warmup=3"], r"lr_schedule: .*unexpected keyword argument 'warmup'"),
    (["optim.lr=-1.0"], r"optim: Invalid learning rate: -1.0"),
    (["+optim.momentum=0.9"], r"optim: .*unexpected keyword argument 'momentum'"),
])  # fmt: skip
def test_a_bad_optimizer_or_schedule_node_is_refused_before_anything_is_written(train_cfg, tmp_path, overrides,
                                                                               message):  # fmt: skip
    with pytest.raises(ConfigError, match=message):
        train(train_cfg(tmp_path, *overrides))
    assert not (tmp_path / "config.json").exists() and not (tmp_path / "metrics.json").exists()


def test_the_check_names_the_node_of_a_bad_value():
    trainer = SimpleNamespace(max_steps=10, callbacks=[])
    with pytest.raises(ValueError, match=r"^lr_schedule.name: unknown schedule 'step'"):
        check_optimization({"_target_": "torch.optim.AdamW", "_partial_": True},
                           {"_target_": "samenav.train.schedule.schedule_factor", "_partial_": True, "name": "step"},
                           trainer)  # fmt: skip
