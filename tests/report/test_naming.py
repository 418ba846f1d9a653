"""Runs are named <experiment>/<row>/s<seed> (plain runs train/s<seed>), grouped and tagged, in every logger."""

from __future__ import annotations

from pathlib import Path

import yaml

from samenav.report.naming import run_name
from samenav.tables.reproduce import ROOT, row_overrides
from samenav.tables.spec import load_specs
from samenav.train.config import compose_config
from samenav.train.run import _instantiate_all


def names(overrides: list[str], tmp_path: Path) -> tuple[str, str, list[str]]:
    cfg = compose_config("train", ["profile=smoke", *overrides], tmp_path)
    return str(cfg.run_name), str(cfg.run_group), list(cfg.run_tags)


def test_the_run_name_follows_the_rule(tmp_path: Path) -> None:
    assert names([], tmp_path) == ("train/s0", "train", ["profile:smoke", "data:seven_tasks"])
    assert names(["seed=3", "data=single"], tmp_path) == ("train/s3", "train", ["profile:smoke", "data:single"])
    assert names(["+experiment=moe_routing"], tmp_path) == (
        "moe_routing/s0", "moe_routing", ["profile:smoke", "data:r2r_reverie_objnav"])
    # a job of the table's sweep (python -m samenav.train -m +experiment=moe_routing) names its row
    row = names(["+experiment=moe_routing", "+experiment/rows/moe_routing=token", "seed=2"], tmp_path)
    assert row[:2] == ("moe_routing/token/s2", "moe_routing")
    assert names(["run_name=mine", "run_group=tries"], tmp_path)[:2] == ("mine", "tries")
    assert str(compose_config("eval", ["profile=smoke", "seed=1"], tmp_path).run_name) == "eval/s1"
    assert run_name("train", 0, "moe_routing", "same") == "moe_routing/same/s0"


def test_reproduce_names_each_row_and_the_loggers_carry_the_name(tmp_path: Path) -> None:
    specs = load_specs(ROOT / "experiments" / "specs")
    spec = specs["moe_routing"]
    overrides = [*row_overrides(spec, spec.row("same"), "smoke", 0), "logger=wandb"]
    assert names(overrides, tmp_path)[:2] == ("moe_routing/same/s0", "moe_routing")
    cfg = compose_config("train", overrides, tmp_path)
    wandb = cfg.logger.wandb
    assert (wandb.name, wandb.group, list(wandb.tags)) == ("moe_routing/same/s0", "moe_routing",
                                                           ["profile:smoke", "data:r2r_reverie_objnav"])
    csv = _instantiate_all(compose_config("train", ["profile=smoke", "logger=csv"], tmp_path).logger, "logger")
    assert [type(x).__name__ for x in csv] == ["CSVLogger"]


def test_the_whole_config_is_logged_as_hyperparameters(finished_run: Path) -> None:
    hparams = yaml.safe_load((finished_run / "csv" / "hparams.yaml").read_text())
    assert hparams["run_name"] == "train/s0" and hparams["run_group"] == "train"
    assert hparams["run_tags"] == ["profile:smoke", "data:seven_tasks"]
    assert hparams["data"]["val_tasks"] == ["r2r", "reverie"] and hparams["trainer"]["max_steps"] == 2
