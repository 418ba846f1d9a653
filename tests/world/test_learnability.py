"""The world is solvable only by reading and looking: the words match the geometry, the views show what the words
name (with one visual vocabulary for all houses), and the instruction is needed to tell the goal apart."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from samenav.data.episode import Episode
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.sim.graph import Connectivity
from samenav.world import catalog
from samenav.world.build import read_manifest, rebuild_house
from samenav.world.camera import VisualVocabulary
from samenav.world.language.phrases import TURNS


@pytest.fixture(scope="module")
def world(tiny_world: Path) -> tuple[DataLayout, Connectivity]:
    layout = DataLayout(tiny_world)
    return layout, Connectivity.load(layout.connectivity)


def _vocab(root: Path) -> VisualVocabulary:
    cam = read_manifest(root)["config"]["camera"]
    return VisualVocabulary(cam["feature_dim"], cam["vocab_seed"])


def _first_edge_turn(e: Episode, graphs: Connectivity) -> float:
    g = graphs[e.scan]
    d = g.positions[g.index[e.path[1]]] - g.positions[g.index[e.path[0]]]
    return math.remainder(math.atan2(d[0], d[1]) - e.heading, 2 * math.pi)


def test_turn_words_are_the_real_turns(world: tuple[DataLayout, Connectivity]) -> None:
    layout, graphs = world
    checked = 0
    for split in ("train", "val_unseen"):
        for e in read_episodes("r2r", split, layout, graphs=graphs):
            text = e.instruction.lower()
            for side, sign in (("left", -1), ("right", 1)):
                if any(text.startswith(p) for p in TURNS[side] + TURNS[f"slight_{side}"]):
                    assert sign * _first_edge_turn(e, graphs) > math.radians(30), (e.instr_id, e.instruction)
                    checked += 1
    assert checked >= 10


def test_the_stop_object_is_seen_at_the_goal(world: tuple[DataLayout, Connectivity]) -> None:
    layout, graphs = world
    bboxes = json.loads(layout.path("reverie_bboxes").read_text())
    named = found = 0
    names = sorted({s.name for s in catalog.CATEGORY_SPECS.values()}, key=len, reverse=True)
    for e in read_episodes("r2r", "train", layout, graphs=graphs):
        last = e.instruction.rstrip(".").split(". ")[-1].lower()
        for room in catalog.ROOM_NAMES.values():  # "tv room", "toilet room" are rooms, not objects
            last = last.replace(room, "")
        said = [n for n in names if f" {n}" in f" {last}"]
        if not said:
            continue
        named += 1
        seen = {o["name"] for o in bboxes[f"{e.scan}_{e.path[-1]}"].values()}
        found += said[0] in seen
    assert named >= 20 and found / named >= 0.95


def test_views_show_the_room_type(tiny_world: Path, world: tuple[DataLayout, Connectivity]) -> None:
    layout, _ = world
    vocab = _vocab(tiny_world)
    rooms = np.stack([vocab.room(t) for t in catalog.ROOM_TYPES])
    hits = total = 0
    with h5py.File(layout.path("view_features"), "r") as f:
        for scan in read_manifest(tiny_world)["houses"]["val_unseen"]:  # an unseen house: same vocabulary
            house = rebuild_house(tiny_world, scan)
            for v, vp in enumerate(house.vp_ids):
                level = f[f"{scan}_{vp}"][12:24].mean(axis=0)
                hits += catalog.ROOM_TYPES[int(np.argmax(rooms @ level))] == house.room_of(v).rtype
                total += 1
    assert hits / total >= 0.6, f"room type decodable from {hits}/{total} panoramas"


def test_views_toward_the_target_show_its_category(tiny_world: Path, world: tuple[DataLayout, Connectivity]) -> None:
    layout, graphs = world
    vocab = _vocab(tiny_world)
    bboxes = json.loads(layout.path("reverie_bboxes").read_text())
    better = total = 0
    with h5py.File(layout.path("view_features"), "r") as f:
        for e in read_episodes("reverie", "train", layout, graphs=graphs)[::3]:
            category = next(c for c, s in catalog.CATEGORY_SPECS.items() if s.name == e.target)
            for vp in e.goal_vps:
                feats = f[f"{e.scan}_{vp}"][:]
                scores = feats @ vocab.category(category)
                views = bboxes[f"{e.scan}_{vp}"][e.obj_id]["visible_pos"]
                better += scores[views].max() > np.median(scores)
                total += 1
    assert total >= 20 and better / total >= 0.9


def test_goals_need_the_instruction(world: tuple[DataLayout, Connectivity]) -> None:
    """Many goals are as far from the start as the true one, and REVERIE targets have same-category distractors."""
    layout, graphs = world
    alternatives = []
    for e in read_episodes("r2r", "train", layout, graphs=graphs):
        g = graphs[e.scan]
        d = g.dist[g.index[e.start_vp]]
        alternatives.append(int(((d > 0.8 * e.distance) & (d < 1.2 * e.distance)).sum()))
    assert np.median(alternatives) >= 8
    with_distractor = 0
    episodes = read_episodes("reverie", "train", layout, graphs=graphs)
    bboxes = json.loads(layout.path("reverie_bboxes").read_text())
    for e in episodes:
        same = {(k, oid) for k, objs in bboxes.items() if k.startswith(e.scan)
                for oid, o in objs.items() if o["name"] == e.target and oid != e.obj_id}  # fmt: skip
        with_distractor += bool(same)
    assert with_distractor / len(episodes) >= 0.3


def test_the_target_is_among_the_object_features_at_its_goals(world: tuple[DataLayout, Connectivity]) -> None:
    """Grounding can really run: the REVERIE target is a candidate object at every goal viewpoint, and the SOON
    ``pseudo_label.idx`` points at the target's row of the SOON object features."""
    from samenav.sim.features import FeatureStore, ObjectStore

    layout, graphs = world
    views = FeatureStore(layout.path("view_features"))
    reverie = ObjectStore(layout.object_features("reverie"))
    for e in read_episodes("reverie", "val_unseen", layout, graphs=graphs):
        assert views[e.scan, e.start_vp].shape == (36, 512)
        for vp in e.goal_vps:
            assert e.obj_id in reverie[e.scan, vp].ids, (e.instr_id, vp)
    soon = ObjectStore(layout.object_features("soon"))
    for e in read_episodes("soon", "val_unseen", layout, graphs=graphs):
        for vp, box in e.extra["bboxes"].items():
            objs = soon[e.scan, vp]
            assert objs.ids[box["pseudo_label"]["idx"]] == str(box["pseudo_label"]["obj_id"]) == e.obj_id
