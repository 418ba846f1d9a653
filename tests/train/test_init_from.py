"""``init_from`` through the trainer, and convert -> train / convert -> eval end to end on the tiny world.

The starting point is what a DUET / ScaleVLN user has: a checkpoint under DUET's names, saved the way DUET's agent
saves it. It is made here from a seeded tiny policy (``export_duet_state_dict``), so every value that arrives can
be checked against the policy it came from.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from samenav import convert
from samenav.errors import CheckpointMismatchError, CheckpointNotFoundError
from samenav.eval import evaluate
from samenav.models import build_policy, export_duet_state_dict
from samenav.train.run import build_module, train


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """A seeded tiny policy, its DUET-format file and the samenav policy file ``samenav.convert`` makes of it."""
    folder = tmp_path_factory.mktemp("init_from")
    torch.manual_seed(123)
    policy = build_policy("tiny")
    duet = folder / "duet_best_val_unseen"
    exported = export_duet_state_dict(policy)
    torch.save({"vln_bert": {"epoch": 5, "state_dict": {f"vln_bert.{k}": v for k, v in exported.items()},
                             "optimizer": {}}}, duet)  # fmt: skip
    converted = folder / "converted.pt"
    assert convert.main([str(duet), "model=tiny", f"out={converted}"]) == 0
    return {"state": {k: v.clone() for k, v in policy.state_dict().items()}, "duet": duet, "converted": converted}


def assert_arrived(policy: torch.nn.Module, state: dict[str, torch.Tensor]) -> None:
    """Every tensor of ``state`` is in ``policy``; into an expert stack, every expert is a copy (upcycling)."""
    ours = policy.state_dict()
    for name, value in state.items():
        if ours[name].dim() == value.dim() + 1:
            assert all(torch.equal(expert, value) for expert in ours[name]), name
        else:
            assert torch.equal(ours[name], value), name


@pytest.mark.parametrize("kind", ["duet", "converted"])
@pytest.mark.parametrize("init_source", ["auto", "named"])
def test_init_from_loads_each_format(train_cfg, source, tmp_path: Path, kind: str, init_source: str) -> None:
    named = {"duet": "scalevln", "converted": "samenav"}[kind]
    cfg = train_cfg(tmp_path, f"init_from={source[kind]}", f"init_source={named if init_source == 'named' else 'auto'}")
    module = build_module(cfg)
    assert module.policy.moe_config.routing == "multi"  # the smoke profile trains SAME: the dense weights upcycle
    assert_arrived(module.policy, source["state"])
    report = module.init_report
    assert report.unexpected == [] and report.upcycled
    assert report.missing and all(".router." in k or ".routing_feature." in k for k in report.missing)


def test_init_from_a_training_checkpoint(train_cfg, finished_run: Path, tmp_path: Path) -> None:
    """A samenav Lightning ``.ckpt`` (what training writes) is read too, its ``policy.`` prefix removed."""
    ckpt = finished_run / "checkpoints" / "best.ckpt"
    module = build_module(train_cfg(tmp_path, f"init_from={ckpt}"))
    saved = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    assert_arrived(module.policy, {k.removeprefix("policy."): v for k, v in saved.items()})


def test_a_named_source_that_disagrees_with_the_file_is_one_clear_error(train_cfg, source, tmp_path: Path) -> None:
    with pytest.raises(CheckpointMismatchError, match=r"is a duet checkpoint, not samenav; use source auto"):
        build_module(train_cfg(tmp_path, f"init_from={source['duet']}", "init_source=samenav"))
    with pytest.raises(CheckpointMismatchError, match=r"is a samenav checkpoint, not duet"):
        build_module(train_cfg(tmp_path, f"init_from={source['converted']}", "init_source=duet"))


def test_bad_init_from_files_fail_naming_the_file(train_cfg, tmp_path: Path) -> None:
    with pytest.raises(CheckpointNotFoundError, match=r"init_from=.*nope\.pt"):
        build_module(train_cfg(tmp_path, f"init_from={tmp_path / 'nope.pt'}"))
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointMismatchError, match=r"garbage\.pt.*not a readable weights-only torch checkpoint"):
        build_module(train_cfg(tmp_path, f"init_from={garbage}"))
    torch.save({"state_dict": {"foo.weight": torch.zeros(2)}}, tmp_path / "other.pt")
    with pytest.raises(CheckpointMismatchError, match=r"cannot tell which codebase wrote it"):
        build_module(train_cfg(tmp_path, f"init_from={tmp_path / 'other.pt'}"))


@pytest.mark.parametrize("kind", ["duet", "converted"])
def test_init_from_a_checkpoint_of_other_sizes_names_the_override(train_cfg, source, tmp_path: Path,
                                                                  kind: str) -> None:
    with pytest.raises(CheckpointMismatchError, match=r"overrides that fit this checkpoint.*: model.img_feat_dim=512"):
        build_module(train_cfg(tmp_path, f"init_from={source[kind]}", "model.img_feat_dim=768"))


def test_convert_then_train_and_convert_then_eval(train_cfg, eval_cfg, source, tmp_path: Path) -> None:
    """convert -> train: ``python -m samenav.train profile=smoke init_from=<DUET file>`` with lr 0 (the weights stay
    what arrived, so the checkpoint it writes must hold the DUET file's values); convert -> eval:
    ``python -m samenav.eval ckpt=<converted file>`` scores exactly what that training checkpoint scores."""
    run = tmp_path / "run"
    train(train_cfg(run, f"init_from={source['duet']}", "moe/routing=none", "optim.lr=0.0", "trainer.max_steps=2",
                    "trainer.val_check_interval=2", "evaluate=false"))  # dense DUET, as the file is
    last = run / "checkpoints" / "last.ckpt"
    saved = torch.load(last, map_location="cpu", weights_only=True)
    assert saved["global_step"] == 2
    policy = build_policy("tiny")
    policy.load_state_dict({k.removeprefix("policy."): v for k, v in saved["state_dict"].items()})
    assert_arrived(policy, source["state"])

    from_converted = evaluate(eval_cfg(tmp_path / "converted", f"ckpt={source['converted']}"))
    from_training = evaluate(eval_cfg(tmp_path / "training", f"ckpt={last}"))
    assert from_converted["run"]["ckpt"] == str(source["converted"])
    scores = {k: v for k, v in from_converted.items() if k != "run"}
    assert "val_unseen/r2r/sr" in scores
    assert scores == {k: v for k, v in from_training.items() if k != "run"}
    assert (tmp_path / "converted" / "submissions" / "submit_r2r_val_unseen.json").is_file()
