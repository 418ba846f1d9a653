"""Bad input: one clear message naming what is wrong, a non-zero exit code, and nothing already written lost."""

from __future__ import annotations

import pytest

from samenav.eval import evaluate
from samenav.train.errors import (
    CheckpointMismatchError,
    CheckpointNotFoundError,
    ConfigError,
    DataNotFoundError,
    SamenavRunError,
)
from samenav.train.run import train


def test_missing_data_folder(train_cfg, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(DataNotFoundError, match="nowhere does not exist"):
        train(train_cfg(out, f"data.root={tmp_path / 'nowhere'}"))
    assert not out.exists()  # nothing was written for a run that could not start


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("+data.train_tasks.r2r_typo=1", "unknown task 'r2r_typo'; valid tasks: r2r, rxr_en"),
        ("data.val_tasks=[objectnav]", "unknown task 'objectnav'"),
        ("data.val_tasks=[scalevln]", "scalevln' has no validation splits"),
        ("data.batching=shuffled", "data.batching must be 'sequential' or 'mix'"),
        ("model.img_feat_dim=768", "model.img_feat_dim=768 but the view features"),
    ],
)
def test_bad_config_values(train_cfg, tmp_path, override, message):
    with pytest.raises(ConfigError, match=message) as err:
        train(train_cfg(tmp_path / "run", override))
    assert err.value.exit_code == 2
    assert not (tmp_path / "run" / "metrics.json").exists()


def test_checkpoint_from_another_model_configuration(train_cfg, finished_run):
    before = (finished_run / "metrics.json").read_bytes()
    ckpt_before = (finished_run / "checkpoints" / "last.ckpt").read_bytes()
    with pytest.raises(CheckpointMismatchError, match=r"different model configuration(.|\n)*hidden_size"):
        train(train_cfg(finished_run, "model.hidden_size=32", "ckpt_path=last"))
    assert (finished_run / "metrics.json").read_bytes() == before
    assert (finished_run / "checkpoints" / "last.ckpt").read_bytes() == ckpt_before


def test_eval_of_a_checkpoint_with_a_mismatching_config(eval_cfg, finished_run, tmp_path):
    ckpt = finished_run / "checkpoints" / "last.ckpt"
    with pytest.raises(CheckpointMismatchError, match="shape differs"):
        evaluate(eval_cfg(tmp_path / "ev", f"ckpt={ckpt}", "use_ckpt_config=false", "model.hidden_size=32"))


@pytest.mark.parametrize("override", ["ckpt_path=/nowhere/last.ckpt"])
def test_missing_checkpoint_file(train_cfg, tmp_path, override):
    with pytest.raises(CheckpointNotFoundError, match=r"/nowhere/last\.ckpt does not exist"):
        train(train_cfg(tmp_path / "run", override))


def test_a_file_that_is_not_a_checkpoint(eval_cfg, tmp_path):
    junk = tmp_path / "junk.ckpt"
    junk.write_text("not a checkpoint")
    with pytest.raises(CheckpointMismatchError, match="not a readable checkpoint"):
        evaluate(eval_cfg(tmp_path / "ev", f"ckpt={junk}"))


def test_eval_needs_a_checkpoint_or_the_random_policy(eval_cfg, tmp_path):
    with pytest.raises(ConfigError, match="needs ckpt=PATH"):
        evaluate(eval_cfg(tmp_path / "ev"))
    with pytest.raises(SamenavRunError, match="policy must be one of checkpoint, random"):
        evaluate(eval_cfg(tmp_path / "ev", "policy=oracle"))
