"""The readers load every task of the procedural world: the world writes the real formats, the readers read them."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from samenav.data.episode import SPLITS, TASKS
from samenav.data.layout import DataLayout
from samenav.data.readers import MAX_TOKENS, read_episodes
from samenav.data.tokenizer import default_tokenizer
from samenav.sim.graph import Connectivity

PRE_ENCODED = ("r2r", "reverie", "soon", "scalevln")  # files carry ids next to the text: they must agree


@pytest.fixture(scope="module")
def world(request: pytest.FixtureRequest) -> tuple[DataLayout, Connectivity]:
    if not hasattr(importlib.import_module("samenav.world"), "generate"):
        pytest.skip("samenav.world.generate is not written yet (procedural world, issue 3)")
    layout = DataLayout(request.getfixturevalue("tiny_world"))
    return layout, Connectivity.load(layout.connectivity)


@pytest.mark.parametrize("task", TASKS)
def test_world_roundtrip(world: tuple[DataLayout, Connectivity], task: str) -> None:
    layout, graphs = world
    splits = [s for s in SPLITS if Path(layout.annotations(task, s)).exists()]
    assert "train" in splits, f"the world wrote no {task} training file at {layout.annotations(task, 'train')}"
    tok = default_tokenizer()
    for split in splits:
        episodes = read_episodes(task, split, layout, graphs=graphs)
        assert episodes, f"{task}/{split}: no episodes"
        assert len({e.instr_id for e in episodes}) == len(episodes), f"{task}/{split}: duplicated instr_id"
        for e in episodes:
            g = graphs[e.scan]
            assert e.task == task and e.start_vp in g.index
            assert e.instr_encoding[0] == tok.cls_id and len(e.instr_encoding) <= MAX_TOKENS[task]
            if task in PRE_ENCODED:
                assert e.instr_encoding == tuple(tok.encode(e.instruction)[: MAX_TOKENS[task]]), e.instr_id
            if split == "test":
                continue
            assert e.path and e.path[0] == e.start_vp and e.goal_vps, f"{task}/{split}/{e.instr_id}: no reference"
            assert e.path[-1] in e.goal_vps or task == "r2r_ce", f"{task}/{split}/{e.instr_id}: path misses goal"
            if task != "r2r_ce":  # continuous paths are snapped, not walked on the graph
                assert all(g.is_edge(a, b) for a, b in zip(e.path, e.path[1:])), f"{e.instr_id}: path leaves graph"
