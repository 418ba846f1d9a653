"""The datamodule gets the procedural world handed in (``WorldSource``), never imports it: generation and the
continuous tasks' houses go through the source it was given, and without one it says so instead of guessing."""

from __future__ import annotations

import pickle
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pytest

from samenav.data.datamodule import NavDataModule
from samenav.data.layout import DataLayout
from samenav.errors import ConfigError
from samenav.world.source import ProceduralWorld


class RecordingSource:
    """A ``WorldSource`` that records what the datamodule asks of it."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def ensure(self, root: Path, preset: str, seed: int, layout: DataLayout) -> Path:
        self.calls.append(("ensure", root, preset, seed, layout.name))
        return root

    def continuous_available(self, root: Path, files: Iterable[Path]) -> bool:
        self.calls.append(("available", root))
        return True

    def continuous(self, root: Path, graphs: Mapping[str, Any]) -> Any:
        self.calls.append(("continuous", root))
        return "the continuous world"


def test_the_datamodule_generates_and_rebuilds_through_its_source(tmp_path: Path) -> None:
    source = RecordingSource()
    dm = NavDataModule(world_dir=tmp_path / "w", train_tasks=["r2r"], val_tasks=["r2r", "r2r_ce"], world=source,
                       world_preset="small", world_seed=3)  # fmt: skip
    assert dm.ensure_data() == tmp_path / "w"
    assert source.calls == [("ensure", tmp_path / "w", "small", 3, "samenav")]
    assert dm.eval_tasks == ["r2r", "r2r_ce"] and source.calls[-1] == ("available", tmp_path / "w")
    dm.resources._graphs = {}  # no connectivity needed to hand the graphs over
    assert dm.resources.continuous_world == "the continuous world"
    assert source.calls[-1] == ("continuous", tmp_path / "w")


def test_without_a_source_nothing_is_generated_and_continuous_tasks_are_skipped(tmp_path: Path) -> None:
    dm = NavDataModule(world_dir=tmp_path / "w", train_tasks=["r2r"], val_tasks=["r2r", "r2r_ce"])
    with pytest.raises(ConfigError, match=r"no world source was given \(NavDataModule\(world="):
        dm.ensure_data()
    assert not (tmp_path / "w").exists()
    assert dm.eval_tasks == ["r2r"]
    with pytest.raises(ConfigError, match="continuous tasks need a world source"):
        _ = dm.resources.continuous_world


def test_the_procedural_source_travels_to_spawned_ranks(tiny_world: Path) -> None:
    dm = NavDataModule(tiny_world, ["r2r"], ["r2r", "r2r_ce"], world=ProceduralWorld())
    copy = pickle.loads(pickle.dumps(dm.resources))
    assert isinstance(copy.world, ProceduralWorld)
    scan = next(iter(copy.graphs))
    assert copy.continuous_world.space(scan).scan == scan  # the copy rebuilds the house itself
