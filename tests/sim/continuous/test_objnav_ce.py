"""ObjectNav in continuous space: Habitat's success rule, SPL and SoftSPL on hand-built cases, the Habitat
ObjectNav-v1 reader and its bad input, the generated episodes, and the privileged follower / random control on the
tiny world."""

from __future__ import annotations

import dataclasses
import gzip
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from samenav.data.episode import Episode
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.metrics.continuous import OBJECTNAV_SUCCESS_DISTANCE, evaluate_continuous, score_objectnav
from samenav.metrics.evaluate import metric_keys
from samenav.sim.continuous import ContinuousNavEnv, ContinuousWorld, HouseSpace, to_habitat
from samenav.sim.continuous.oracle import follow_goal, random_waypoints
from samenav.sim.coords import habitat_rotation
from samenav.sim.features import FeatureStore
from samenav.sim.graph import Connectivity
from samenav.world.house import House, Room
from samenav.world.source import ProceduralWorld, continuous_available, continuous_world

# Room A 0..3 x 0..4 and room B 3..6 x 0..4, a door at x = 3, y in [1.5, 2.5]; the goal's view points are a few
# points around (4.5, 2) in room B, the agent starts at (1, 2): the straight line y = 2 runs through the door.
VIEWS = [(4.5, 2.0), (4.6, 2.0), (4.5, 2.1), (4.6, 2.1)]


def two_rooms() -> HouseSpace:
    walls = np.array([[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0], [3, 0, 3, 1.5], [3, 2.5, 3, 4]], float)
    rooms = [Room(0, 0, "living room", 0, 0, 3, 4), Room(1, 0, "bedroom", 3, 0, 6, 4)]
    pos = np.array([[1.5, 2.0, 1.5], [4.5, 2.0, 1.5]])
    house = House("rooms", 0, "val_unseen", 1, [0.0], rooms, [], [walls], ["a", "b"], pos, np.full(2, 1.5),
                  np.array([0, 1]), np.zeros(2, int), np.zeros(2), np.zeros((2, 2), bool), np.ones((2, 2), bool))
    return HouseSpace(house)


def objnav_episode(start: tuple[float, float] = (1.0, 2.0), views: list[tuple[float, float]] = VIEWS) -> Episode:
    pts = np.array([to_habitat((x, y, 0.0)) for x, y in views])
    extra = {"start_position": to_habitat((*start, 0.0)), "start_rotation": habitat_rotation(math.pi / 2),
             "object_category": "bed", "objects": ({"object_id": 1, "position": (5.0, 0.5, -2.0)},),
             "view_points": pts}  # fmt: skip
    return Episode(task="objnav_ce", instr_id="rooms_0", scan="rooms", start_vp="", heading=math.pi / 2,
                   instruction="bed", instr_encoding=(101, 102), target="bed", extra=extra)  # fmt: skip


def line(a: tuple[float, float], b: tuple[float, float], step: float = 0.25) -> list[list[float]]:
    n = max(1, math.ceil(math.dist(a, b) / step))
    return [to_habitat((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n, 0.0)) for k in range(n + 1)]


def test_success_spl_and_soft_spl_of_hand_built_paths() -> None:
    world = ContinuousWorld.from_spaces([two_rooms()])
    ep = objnav_episode()
    shortest = 3.5  # in sight through the door: (1, 2) -> (4.5, 2)
    inside = score_objectnav(world, ep, line((1.0, 2.0), (4.41, 2.0)))  # stops 0.09 m from a view point
    assert inside["ne"] == pytest.approx(0.09, abs=1e-6) and inside["sr"] == 1.0 and inside["osr"] == 1.0
    assert inside["tl"] == pytest.approx(3.41) and inside["spl"] == pytest.approx(1.0)  # shorter than L: max(L, TL)
    assert inside["soft_spl"] == pytest.approx(1 - 0.09 / shortest)
    outside = score_objectnav(world, ep, line((1.0, 2.0), (4.39, 2.0)))  # 0.11 m: not a success
    assert outside["ne"] == pytest.approx(0.11, abs=1e-6) and outside["sr"] == 0.0 and outside["spl"] == 0.0
    assert outside["osr"] == 0.0 and outside["soft_spl"] == pytest.approx(1 - 0.11 / shortest)
    detour = line((1.0, 2.0), (1.0, 3.5)) + line((1.0, 3.5), (4.55, 2.0))[1:]  # arrives between view points
    d = score_objectnav(world, ep, detour)
    tl = 1.5 + math.hypot(3.55, 1.5)
    assert d["sr"] == 1.0 and d["tl"] == pytest.approx(tl) and d["spl"] == pytest.approx(shortest / tl)
    passed = score_objectnav(world, ep, line((1.0, 2.0), (4.5, 2.0)) + line((4.5, 2.0), (2.0, 2.0))[1:])
    assert passed["osr"] == 1.0 and passed["sr"] == 0.0 and passed["ne"] == pytest.approx(2.5)
    walled = score_objectnav(world, objnav_episode(start=(1.0, 0.5)), line((1.0, 0.5), (2.5, 0.5)))
    assert walled["ne"] > math.hypot(2.0, 1.5)  # geodesic around the door jamb, not through the wall x = 3
    metrics = evaluate_continuous([ep], [{"instr_id": ep.instr_id, "positions": line((1.0, 2.0), (4.41, 2.0))}],
                                  world)  # fmt: skip
    assert set(metrics) == {"tl", "ne", "sr", "osr", "spl", "soft_spl", "num_episodes", "missing"}
    assert tuple(k for k in metrics if k not in ("num_episodes", "missing")) == metric_keys("objnav_ce")
    r2r_ce = dataclasses.replace(ep, task="r2r_ce", instr_id="other")
    with pytest.raises(ValueError, match="several tasks"):
        evaluate_continuous([ep, r2r_ce], [], world)
    assert metrics["sr"] == 100.0 and metrics["soft_spl"] == pytest.approx(100 * (1 - 0.09 / shortest))
    missing = evaluate_continuous([ep], [], world)
    assert missing["sr"] == missing["soft_spl"] == 0.0 and missing["ne"] == pytest.approx(shortest)
    assert evaluate_continuous([ep], [{"instr_id": ep.instr_id, "positions": line((1.0, 2.0), (4.39, 2.0))}], world,
                               threshold=0.2)["sr"] == 100.0  # fmt: skip
    assert OBJECTNAV_SUCCESS_DISTANCE == 0.1


def test_start_outside_free_space_is_named() -> None:
    world = ContinuousWorld.from_spaces([two_rooms()])
    env = ContinuousNavEnv(world, views=None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"episode rooms_0: start position \(3\.00, 1\.00\).*inside a wall's margin"):
        env.reset([objnav_episode(start=(3.0, 1.0))])


def _dataset(tmp_path: Path, goals_by_category: dict, episodes: list) -> Path:
    split = tmp_path / "ObjectNav_CE" / "val_unseen"
    (split / "content").mkdir(parents=True)
    main = {"category_to_task_category_id": {"bed": 0}, "category_to_mp3d_category_id": {"bed": 0}, "episodes": []}
    (split / "val_unseen.json.gz").write_bytes(gzip.compress(json.dumps(main).encode()))
    content = {"episodes": episodes, "goals_by_category": goals_by_category}
    (split / "content" / "rooms.json.gz").write_bytes(gzip.compress(json.dumps(content).encode()))
    return split / "val_unseen.json.gz"


GOAL = {"object_id": 1, "object_name": "bed_1", "object_category": "bed", "position": [5.0, 0.5, -2.0],
        "view_points": [{"agent_state": {"position": to_habitat((x, y, 0.0)), "rotation": [0, 0, 0, 1]}, "iou": None}
                        for x, y in VIEWS]}  # fmt: skip
EPISODE = {"episode_id": "0", "scene_id": "mp3d/rooms/rooms.glb", "start_position": [1.0, 0.0, -2.0],
           "start_rotation": habitat_rotation(math.pi / 2), "object_category": "bed", "goals": [],
           "info": {"geodesic_distance": 3.5}}  # fmt: skip


def test_habitat_objectnav_files_read(tmp_path: Path) -> None:
    path = _dataset(tmp_path, {"rooms.glb_bed": [GOAL]}, [EPISODE])
    (ep,) = read_episodes("objnav_ce", "val_unseen", tmp_path, annotations=path)
    assert ep.task == "objnav_ce" and ep.instr_id == "rooms_0" and ep.scan == "rooms" and ep.target == "bed"
    assert ep.instruction == "bed" and ep.heading == pytest.approx(math.pi / 2, abs=1e-5) and ep.distance == 3.5
    np.testing.assert_allclose(ep.extra["view_points"], [to_habitat((x, y, 0.0)) for x, y in VIEWS])
    world = ContinuousWorld.from_spaces([two_rooms()])
    assert score_objectnav(world, ep, line((1.0, 2.0), (4.41, 2.0)))["sr"] == 1.0
    inline = dict(EPISODE, goals=[GOAL], object_category=None)  # dedup_goals input: goals inside the episode
    del inline["object_category"]
    (again,) = read_episodes("objnav_ce", "val_unseen", tmp_path, annotations=_dataset(tmp_path / "b", {}, [inline]))
    assert again.target == "bed" and len(again.extra["view_points"]) == len(VIEWS)


def test_bad_objectnav_input_is_named(tmp_path: Path) -> None:
    path = _dataset(tmp_path, {"rooms.glb_bed": [GOAL]}, [dict(EPISODE, object_category="sofa")])
    with pytest.raises(ValueError, match=r"object_category.*instance in scene rooms.*'rooms\.glb_sofa'"):
        read_episodes("objnav_ce", "val_unseen", tmp_path, annotations=path)
    path = _dataset(tmp_path / "b", {"rooms.glb_bed": [dict(GOAL, view_points=[])]}, [EPISODE])
    with pytest.raises(ValueError, match="view_points"):
        read_episodes("objnav_ce", "val_unseen", tmp_path, annotations=path)
    with pytest.raises(FileNotFoundError, match="ObjectNav-CE split file not found"):
        read_episodes("objnav_ce", "val_unseen", tmp_path / "nowhere")


# --- the tiny world -------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def oce(tiny_world: Path):
    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    eps = [e for s in ("val_seen", "val_unseen", "test") for e in read_episodes("objnav_ce", s, layout, graphs=graphs)]
    return continuous_world(tiny_world, graphs), FeatureStore(layout.path("view_features")), eps


def test_generated_episodes_follow_habitat_layout(tiny_world: Path, oce) -> None:
    world, _, eps = oce
    assert len(eps) >= 8 and len({e.instr_id for e in eps}) == len(eps)
    content = next((tiny_world / "ObjectNav_CE" / "val_unseen" / "content").glob("*.json.gz"))
    data = json.loads(gzip.decompress(content.read_bytes()))
    ep = data["episodes"][0]
    assert set(ep) >= {"episode_id", "scene_id", "start_position", "start_rotation", "object_category", "goals"}
    goal = data["goals_by_category"][f"{Path(ep['scene_id']).name}_{ep['object_category']}"][0]
    assert set(goal) >= {"object_id", "object_category", "position", "view_points"}
    assert set(goal["view_points"][0]["agent_state"]) == {"position", "rotation"}
    for e in eps:
        space = world.space(e.scan)
        start = world.start_state(e)
        assert space.is_free(start.floor, start.x, start.y)
        score = score_objectnav(world, e, [list(e.extra["start_position"])])
        assert 2.0 <= score["ne"] <= 25.5 and score["sr"] == 0.0  # generated 2 .. 25 m from the nearest view point


def test_worlds_without_the_task_files_skip_it(tiny_world: Path, tmp_path: Path) -> None:
    from samenav.data.datamodule import NavDataModule

    def files(root: Path) -> list[Path]:
        return [DataLayout(root).annotations("objnav_ce", s) for s in ("train", "val_seen", "val_unseen", "test")]

    assert continuous_available(tiny_world, files(tiny_world))
    (tmp_path / "world.json").write_text((tiny_world / "world.json").read_text())  # a world from before objnav_ce
    shutil.copytree(tiny_world / "R2R_CE", tmp_path / "R2R_CE")
    assert continuous_available(tmp_path) and not continuous_available(tmp_path, files(tmp_path))
    assert not continuous_available(tmp_path / "nowhere")
    tasks = ["r2r", "r2r_ce", "objnav_ce"]
    assert NavDataModule(tiny_world, ["r2r"], tasks, world=ProceduralWorld()).eval_tasks == tasks
    assert NavDataModule(tmp_path, ["r2r"], tasks, world=ProceduralWorld()).eval_tasks == ["r2r", "r2r_ce"]  # warned
    assert NavDataModule(tiny_world, ["r2r"], tasks).eval_tasks == ["r2r"]  # no world source: no houses to rebuild


def test_follower_reaches_goals_and_random_fails(oce) -> None:
    world, views, eps = oce
    env = ContinuousNavEnv(world, views)
    entries = [e for lo in range(0, len(eps), 8) for e in follow_goal(env, eps[lo : lo + 8])]
    follower = evaluate_continuous(eps, entries, world)
    assert follower["sr"] >= 75.0 and follower["spl"] > 40.0, follower
    rng = np.random.default_rng(0)
    entries = [e for lo in range(0, len(eps), 8) for e in random_waypoints(env, eps[lo : lo + 8], rng)]
    random = evaluate_continuous(eps, entries, world)
    assert random["sr"] <= 15.0 and random["sr"] < follower["sr"] - 50.0, random
