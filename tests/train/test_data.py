"""The multi-task DataModule and the step sampler: ratios, one task per step on every DDP rank, blind control."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from samenav.data.datamodule import NavDataModule, default_val_tasks, task_ratios
from samenav.data.sampler import MultiTaskBatches, TaskSchedule
from samenav.data.tokenizer import default_tokenizer

PAPER = {"scalevln": 10, "r2r": 1, "rxr_en": 1, "cvdn": 1, "reverie": 1, "soon": 1, "objnav": 2}


def fake_episodes(n: int = 32) -> dict[str, list[str]]:
    return {t: [f"{t}-{i}" for i in range(n)] for t in PAPER}  # the sampler only indexes episodes


def test_task_draws_follow_the_papers_ratios():
    schedule = TaskSchedule(list(PAPER), list(PAPER.values()), seed=0, global_batch=8)
    counts = Counter(schedule.task_at(s) for s in range(17000))
    for task, ratio in PAPER.items():
        assert counts[task] / 17000 == pytest.approx(ratio / 17, abs=0.012), task


def test_every_rank_draws_the_same_task_and_a_disjoint_shard_each_step():
    # 32 episodes per task, global batch 8: epochs never straddle a step, so shards must be disjoint
    ranks = [MultiTaskBatches(fake_episodes(), PAPER, batch_size=4, seed=3, rank=r, world_size=2) for r in (0, 1)]
    for step in range(300):
        a, b = ranks[0][step], ranks[1][step]
        assert {e.split("-")[0] for e in a + b} == {ranks[0].task_at(step)}
        assert not set(a) & set(b)


def test_the_batch_of_a_step_does_not_depend_on_what_was_asked_before():
    fresh = MultiTaskBatches(fake_episodes(), PAPER, batch_size=4, seed=3)
    walked = MultiTaskBatches(fake_episodes(), PAPER, batch_size=4, seed=3)
    for step in range(1200):
        walked[step]
    assert fresh[1100] == walked[1100] and fresh[3] == walked[3]
    other_seed = MultiTaskBatches(fake_episodes(), PAPER, batch_size=4, seed=4)
    assert [fresh[s] for s in range(20)] != [other_seed[s] for s in range(20)]


def test_episodes_of_a_task_are_drawn_without_replacement_within_an_epoch():
    only = {"r2r": 1.0}
    batches = MultiTaskBatches({"r2r": [f"e{i}" for i in range(12)]}, only, batch_size=4, seed=0)
    first_epoch = batches[0] + batches[1] + batches[2]
    assert sorted(first_epoch) == sorted(f"e{i}" for i in range(12))


def test_mix_batching_mixes_tasks_inside_a_batch():
    mixed = MultiTaskBatches(fake_episodes(), PAPER, batch_size=16, seed=0, batching="mix")
    assert np.mean([len({e.split("-")[0] for e in mixed[s]}) for s in range(50)]) > 2


def test_task_lists_and_validation_defaults():
    assert task_ratios("reverie") == {"reverie": 1.0}
    assert task_ratios(["r2r", "soon"]) == {"r2r": 1.0, "soon": 1.0}
    assert default_val_tasks(task_ratios(PAPER)) == ["r2r", "rxr_en", "cvdn", "reverie", "soon", "objnav"]


def test_blind_empties_every_instruction_to_cls_sep(tiny_world):
    tok = default_tokenizer()
    dm = NavDataModule(tiny_world, ["r2r", "reverie", "cvdn"], blind=True, val_splits=["val_unseen"], batch_size=2)
    dm.setup("fit")
    episodes = [ep for eps in dm.train_episodes.values() for ep in eps] + [ep for *_, eps in dm.val_sets for ep in eps]
    assert episodes and all(ep.instr_encoding == (tok.cls_id, tok.sep_id) for ep in episodes)
    assert all(ep.instruction == "" for ep in episodes)
    seeing = NavDataModule(tiny_world, ["r2r"], batch_size=2)
    assert all(len(ep.instr_encoding) > 5 for ep in seeing.episodes("r2r", "train"))
    # the blind control keeps everything else (paths, goals) unchanged
    assert [ep.path for ep in dm.episodes("r2r", "train")] == [ep.path for ep in seeing.episodes("r2r", "train")]


def test_a_user_data_root_is_never_generated_into(tmp_path):
    from samenav.errors import DataNotFoundError

    dm = NavDataModule(tmp_path / "mine", ["r2r"])
    with pytest.raises(DataNotFoundError, match="mine does not exist"):
        dm.ensure_data()
    assert not (tmp_path / "mine").exists()


def test_a_world_from_an_older_preset_is_an_error_not_reused(tiny_world: Path, tmp_path: Path) -> None:
    from samenav.errors import DataNotFoundError
    from samenav.world import generate
    from samenav.world.source import ensure_world

    assert ensure_world(tiny_world, "tiny", 0) == tiny_world  # up to date: reused as it is
    with pytest.raises(DataNotFoundError, match=r"world.json: .*different 'tiny' preset or seed \(differs in seed\)"):
        ensure_world(tiny_world, "tiny", 1)
    old = generate("tiny", tmp_path / "old", seed=0, overrides={"houses.train": 1})
    before = sorted(p.name for p in old.rglob("*"))
    with pytest.raises(DataNotFoundError, match=r"differs in houses.train\); move it away"):
        ensure_world(old, "tiny", 0)
    assert sorted(p.name for p in old.rglob("*")) == before  # nothing touched
