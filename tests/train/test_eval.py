"""``samenav.eval``: a checkpoint or the random control on every task and split -> submissions + metrics.json,
where every number is what ``samenav.score`` computes from the submission file."""

from __future__ import annotations

import json

import pytest

from samenav.eval import evaluate
from samenav.score import parse_args, score
from samenav.train.results import EPISODES_FILE, check_episodes, read_episodes

TASKS = ("r2r", "rxr_en", "reverie", "cvdn", "soon", "objnav")


def scored(tiny_world, task, split, preds_path) -> dict:
    return score(parse_args(["--data-dir", str(tiny_world), "--task", task, "--split", split, "--preds",
                             str(preds_path)]))  # fmt: skip


def test_random_policy_on_every_task_matches_the_scoring_command_and_fails(eval_cfg, tiny_world, tmp_path):
    out = tmp_path / "random"
    metrics = evaluate(eval_cfg(out, "policy=random", "max_episodes=null"))
    assert metrics["run"]["policy"] == "random" and metrics["run"]["status"] == "done"
    for task in TASKS:
        sub = out / "submissions" / f"submit_{task}_val_unseen.json"
        reference = scored(tiny_world, task, "val_unseen", sub)
        assert reference["missing"] == 0
        for key, value in reference.items():
            assert metrics[f"val_unseen/{task}/{key}"] == pytest.approx(value), (task, key)
    # a random walk must not solve instruction following (the acceptance control is < 15 SR)
    assert metrics["val_unseen/r2r/sr"] < 15 and metrics["val_unseen/reverie/sr"] < 15
    # every episode's scores beside metrics.json, averaging to its numbers
    episodes = read_episodes(out / EPISODES_FILE)
    assert {e["task"] for e in episodes} >= set(TASKS) and {e["split"] for e in episodes} == {"val_unseen"}
    assert len({(e["task"], e["instr_id"]) for e in episodes}) == len(episodes)
    check_episodes(episodes, metrics, str(out))


def test_random_policy_is_seeded(eval_cfg, tmp_path):
    a = evaluate(eval_cfg(tmp_path / "a", "policy=random", "seed=1"))
    b = evaluate(eval_cfg(tmp_path / "b", "policy=random", "seed=1"))
    assert {k: v for k, v in a.items() if k != "run"} == {k: v for k, v in b.items() if k != "run"}


def test_checkpoint_eval_uses_the_checkpoints_own_config(eval_cfg, finished_run, tmp_path):
    """A tiny-model checkpoint evaluates under a profile whose default model is different (quick: small)."""
    out = tmp_path / "ckpt"
    ckpt = finished_run / "checkpoints" / "best.ckpt"
    metrics = evaluate(eval_cfg(out, f"ckpt={ckpt}", "profile=quick", "splits=[val_seen,val_unseen]"))
    assert metrics["run"]["ckpt"] == str(ckpt) and metrics["run"]["ckpt_global_step"] == 1
    for split in ("val_seen", "val_unseen"):
        assert f"{split}/score" in metrics
        for task in TASKS:
            assert f"{split}/{task}/sr" in metrics
            entries = json.loads((out / "submissions" / f"submit_{task}_{split}.json").read_text())
            assert len(entries) == 4 and all(e["trajectory"] for e in entries)
    assert (out / "routing_eval.json").is_file()
