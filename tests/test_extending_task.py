"""docs/extending.md, "A new task", done from inside a test: a ninth task is declared here (R2R's reader and
generator under a new name, on a new row of the task embedding), the procedural world writes its files, and the real
training command trains one step on it and evaluates it. Nothing under src/ knows the task."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from samenav import tasks
from samenav.tasks import TaskSpec, get_task, num_tasks, register_task, unregister_task

NAME = "r2r_toy"
FAST = ["profile=smoke", "logger=csv", "~callbacks.progress", "trainer.enable_progress_bar=false",
        "trainer.enable_model_summary=false", "data.val_splits=[val_unseen]", "data.val_max_episodes=2",
        "data.val_batch_size=4", "data.batch_size=2", "eval_splits=[val_unseen]", "eval_max_episodes=3",
        "torch_threads=1", "report=false"]  # fmt: skip


@pytest.fixture
def toy_task() -> Iterator[TaskSpec]:
    """The walk-through's spec, registered for this test only (the registry is the process's)."""
    spec = dataclasses.replace(
        get_task("r2r"),
        name=NAME,
        embedding_id=num_tasks(),  # a row of its own: the task embedding grows to 9 rows
        annotations=NAME,  # no layout names this key, so `path` says where the files are
        path="R2R_TOY/annotations/R2R_TOY_{split}_enc.json",
        max_steps_eval=12,
        world="samenav.world.build:r2r_generator",
        world_code=101,
        paper_stats="",
    )
    register_task(spec)
    tasks.register_configs()  # so the composed `task` node lists its budgets
    try:
        yield spec
    finally:
        unregister_task(NAME)
        tasks.register_configs()


@pytest.mark.slow
def test_a_task_declared_in_the_test_trains_and_evaluates(toy_task: TaskSpec, tmp_path: Path) -> None:
    from samenav.data.readers import read_episodes
    from samenav.train.config import compose_config
    from samenav.train.run import train
    from samenav.world import generate

    counts = {"train": 8, "val_seen": 2, "val_unseen": 3, "test": 2}
    root = generate("tiny", tmp_path / "world", seed=0, overrides={f"episodes.{NAME}": counts})
    manifest = json.loads((root / "world.json").read_text())
    assert manifest["episodes"][NAME] == dict(sorted(counts.items()))  # paths; 3 instructions each
    episodes = read_episodes(NAME, "val_unseen", root)
    assert episodes and {e.task for e in episodes} == {NAME} and episodes[0].task_id == 8

    out = tmp_path / "run"
    cfg = compose_config("train", [*FAST, f"data.root={root}", "data=single", f"data.train_tasks={NAME}",
                                   "moe/routing=task", "trainer.max_steps=1", "trainer.val_check_interval=1"],
                         out)  # fmt: skip
    assert cfg.model.num_tasks == 9 and cfg.task[NAME].max_steps_eval == 12
    returned = train(cfg)

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["status"] == "done"
    assert returned[f"val_unseen/{NAME}/sr"] == metrics[f"val_unseen/{NAME}/sr"]
    for key in ("sr", "spl", "ndtw", "ne"):  # scored by R2R's scorer, as its spec says
        assert isinstance(metrics[f"val_unseen/{NAME}/{key}"], float), key
    assert metrics[f"val_unseen/{NAME}/num_episodes"] == 3
    submission = json.loads((out / "submissions" / f"submit_{NAME}_val_unseen.json").read_text())
    assert {p["instr_id"] for p in submission} == {e.instr_id for e in episodes[:3]}
    state = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)["state_dict"]
    rows = {k: v.shape[0] for k, v in state.items() if k.endswith("task_embedding.weight")}
    assert rows and set(rows.values()) == {9}


def test_the_task_is_gone_after_the_test() -> None:
    assert NAME not in tasks.TASKS and num_tasks() == 8
