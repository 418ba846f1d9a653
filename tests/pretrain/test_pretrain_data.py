"""Pretraining data: training splits only, held-out episodes from training houses, no validation or test house
(a source that has one is refused before anything is trained or written), bad proxy tasks named."""

from __future__ import annotations

import subprocess
import sys

import pytest

from samenav.errors import ConfigError
from samenav.pretrain.data import HELDOUT, PretrainDataModule, split_heldout
from samenav.pretrain.run import pretrain


def test_no_validation_or_test_house_in_the_pretraining_data(world_data):
    unseen = world_data.unseen_houses()
    assert unseen  # the tiny world has val_unseen and test houses, so the check has something to find
    held = {t: eps for _, t, eps in world_data.val_sets}
    for task, episodes in world_data.train_episodes.items():
        assert episodes and not {e.scan for e in episodes} & set(unseen), task
        assert not {e.instr_id for e in episodes} & {e.instr_id for e in held.get(task, [])}  # held out = untrained
    for split, task, episodes in world_data.val_sets:
        assert split == HELDOUT and episodes
        train_ids = {e.instr_id for e in world_data.episodes(task, "train")}
        assert {e.instr_id for e in episodes} <= train_ids  # a share of the training split, in training houses
        assert not {e.scan for e in episodes} & set(unseen)


def test_split_heldout_is_seeded_and_disjoint(world_data):
    eps = world_data.episodes("r2r", "train")
    a_train, a_held = split_heldout(eps, 0.1, None, seed=3)
    _, b_held = split_heldout(eps, 0.1, None, seed=3)
    assert [e.instr_id for e in a_held] == [e.instr_id for e in b_held]
    assert len(a_train) + len(a_held) == len(eps) and len(a_held) == round(0.1 * len(eps))
    assert split_heldout(eps, 0.1, 2, seed=3)[1].__len__() == 2


def test_a_source_in_a_validation_house_is_refused_before_training(pretrain_cfg, tmp_path, monkeypatch):
    real = PretrainDataModule.episodes

    def leaky(self, task, split, *, required=True):
        eps = real(self, task, split, required=required)
        if task == "r2r" and split == "train":  # an "augmentation" built in a validation house
            eps = eps + real(self, "r2r", "val_unseen")[:1]
        return eps

    monkeypatch.setattr(PretrainDataModule, "episodes", leaky)
    out = tmp_path / "run"
    with pytest.raises(ConfigError, match=r"source 'r2r' has training episodes in 1 validation / test house.*"
                                          r"\(\w+ (val_unseen|test)\)"):
        pretrain(pretrain_cfg(out))
    assert not out.exists()  # nothing written


def test_unknown_proxy_task_lists_the_valid_ones(pretrain_cfg, tmp_path):
    with pytest.raises(ConfigError, match="unknown proxy task 'itm'; valid tasks: mlm, mrc, sap, og"):
        pretrain(pretrain_cfg(tmp_path / "run", "+proxy.tasks.itm=1"))
    assert not (tmp_path / "run").exists()


def test_moe_pretraining_is_refused(pretrain_cfg, tmp_path):
    with pytest.raises(ConfigError, match="dense DUET backbone"):
        pretrain(pretrain_cfg(tmp_path / "run", "+moe.routing=multi"))


@pytest.mark.parametrize(("override", "named"), [("+data.sources.r2r_ce=1", "r2r_ce"),
                                                 ("+proxy.tasks.itm=1", "valid tasks: mlm, mrc, sap, og")])
def test_cli_exits_2_on_an_unknown_source_or_proxy_task(override, named, tiny_world, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "samenav.pretrain", "profile=smoke", "logger=csv", f"data.root={tiny_world}",
         override, f"hydra.run.dir={tmp_path / 'run'}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert named in proc.stderr and "valid" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "run" / "policy.pt").exists()


def test_object_mrc_is_duets_reverie_recipe_and_off_by_default(pretrain_cfg, tmp_path):
    """Absent from conf/pretrain.yaml (views only: the cached quick checkpoint's config key stays what it was);
    +experiment=duet_reverie masks objects at DUET's rate; without the world's own object targets it is refused
    before anything is written."""
    assert "mrc_obj_mask_rate" not in pretrain_cfg(tmp_path / "a").proxy
    cfg = pretrain_cfg(tmp_path / "run", "+experiment=duet_reverie")
    assert cfg.proxy.mrc_obj_mask_rate == 0.15 and dict(cfg.data.sources) == {"scalevln": 0, "r2r": 0, "reverie": 1}
    with pytest.raises(ConfigError, match="mrc_obj_mask_rate needs per-object class targets"):
        pretrain(cfg)  # pretrain_cfg names an MRC target file, which has no objects' targets
    assert not (tmp_path / "run").exists()


def test_short_group_names_pick_the_pretraining_groups(tiny_world):
    from samenav.pretrain.config import compose_pretrain_config, expand_overrides

    assert expand_overrides(["profile=smoke", "+experiment=scalevln", "~profile", "data.batch_size=2", "-m"]) == [
        "pretrain/profile=smoke", "+pretrain/experiment=scalevln", "~pretrain/profile", "data.batch_size=2", "-m"]
    cfg = compose_pretrain_config(["profile=smoke", "+experiment=scalevln", f"data.root={tiny_world}"])
    assert cfg.profile_name == "smoke" and cfg.model.hidden_size == 64
    assert dict(cfg.proxy.tasks) == {"mlm": 1, "mrc": 0, "sap": 1, "og": 0}  # ScaleVLN: MLM + SAP
    assert dict(cfg.data.sources) == {"scalevln": 1, "r2r": 1, "reverie": 0}
    quick = compose_pretrain_config([])
    assert quick.profile_name == "quick" and quick.cache and quick.trainer.devices == 2
