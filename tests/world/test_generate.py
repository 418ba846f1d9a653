"""``generate`` writes every task's files, byte-deterministically, with held-out houses for the unseen splits."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.sim.graph import Connectivity
from samenav.world import generate
from samenav.world.build import read_manifest
from samenav.world.writers.view_classes import VIEW_CLASSES_FILE

TASKS = ("r2r", "rxr_en", "reverie", "soon", "cvdn", "objnav", "r2r_ce", "scalevln")


def _hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}  # fmt: skip


@pytest.mark.slow
def test_same_seed_same_bytes(tiny_world: Path, tmp_path: Path) -> None:
    again = generate("tiny", tmp_path / "again", seed=0)
    generated = _hashes(tiny_world)
    generated.pop(VIEW_CLASSES_FILE, None)  # pretraining derives it on first use (tests that pretrain on this world)
    assert _hashes(again) == generated


def test_every_file_of_the_layout_is_written(tiny_world: Path) -> None:
    layout = DataLayout(tiny_world)
    for name in ("view_features", "reverie_bboxes", "reverie_obj_features", "soon_obj_features"):
        assert layout.path(name).is_file(), name
    scans = (layout.connectivity / "scans.txt").read_text().split()
    assert scans and all((layout.connectivity / f"{s}_connectivity.json").is_file() for s in scans)
    for task in TASKS:
        splits = ("train",) if task == "scalevln" else ("train", "val_seen", "val_unseen", "test")
        for split in splits:
            assert layout.annotations(task, split).exists(), f"{task}/{split}"


def test_unseen_splits_use_held_out_houses(tiny_world: Path) -> None:
    houses = read_manifest(tiny_world)["houses"]
    train = set(houses["train"])
    assert not train & set(houses["val_unseen"]) and not train & set(houses["test"])
    assert not set(houses["val_unseen"]) & set(houses["test"])
    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    for task in ("r2r", "reverie", "soon", "cvdn", "objnav", "rxr_en"):
        seen = {e.scan for e in read_episodes(task, "val_seen", layout, graphs=graphs)}
        unseen = {e.scan for e in read_episodes(task, "val_unseen", layout, graphs=graphs)}
        assert seen <= train, task
        assert unseen and not unseen & train, task


def test_unknown_preset_lists_the_valid_ones(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown world preset 'huge'.*paper, small, tiny"):
        generate("huge", tmp_path)


def test_unknown_option_lists_the_valid_ones(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown world option 'house.spacin'.*house.spacing"):
        generate("tiny", tmp_path, overrides={"house.spacin": 2.0})
    with pytest.raises(ValueError, match=r"episodes.r2q: unknown task; valid: r2r"):
        generate("tiny", tmp_path, overrides={"episodes.r2q": {"train": 3}})


def test_output_folder_rules(tmp_path: Path) -> None:
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(FileExistsError, match=r"not empty and holds no generated world"):
        generate("tiny", foreign, overrides={"houses.train": 1})
    assert (foreign / "notes.txt").read_text() == "keep me"
    small = {"houses.train": 1, "episodes.scalevln.train": 3}
    root = generate("tiny", tmp_path / "w", seed=1, overrides=small)
    first = set(read_manifest(root)["houses"]["train"])
    assert generate("tiny", root, seed=2, overrides=small) == root  # a previous world is replaced as a whole
    second = read_manifest(root)
    scenes = {p.stem for p in DataLayout(root).annotations("objnav", "train").iterdir()}
    assert scenes == set(second["houses"]["train"]) and not scenes & first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "w"], "no temporary folders are left behind"


def test_scalevln_houses_hold_only_the_augmentation(tmp_path: Path) -> None:
    """Like ScaleVLN's HM3D scans: extra training-only houses, navigable (connectivity + views), with no other task."""
    extra = {"houses.train": 1, "houses.scalevln": 2, "episodes.scalevln.train": 6}
    root = generate("tiny", tmp_path / "w", seed=1, overrides=extra)
    houses = read_manifest(root)["houses"]
    assert len(houses["scalevln"]) == 2 and not set(houses["scalevln"]) & set(houses["train"])
    layout = DataLayout(root)
    graphs = Connectivity.load(layout.connectivity)
    aug = read_episodes("scalevln", "train", layout, graphs=graphs)
    assert len(aug) == 6 and {ep.scan for ep in aug} == set(houses["scalevln"])
    for task in ("r2r", "reverie", "soon", "cvdn", "rxr_en"):
        assert not {ep.scan for ep in read_episodes(task, "train", layout, graphs=graphs)} & set(houses["scalevln"])
    with pytest.raises(ValueError, match=r"houses.scalevln must be 0 or more"):
        generate("tiny", tmp_path / "bad", overrides={"houses.scalevln": -1})
