"""The Habitat adapter without habitat-sim: its import guard, its coordinate and episode-format conversions, and the
env driven through a stand-in simulator whose navmesh is a hand-made room (what the adapter asks of habitat-sim:
``pathfinder.try_step`` / ``try_step_no_sliding`` / ``is_navigable`` / ``distance_to_closest_obstacle``, an agent
state and RGB observations)."""

from __future__ import annotations

import gzip
import json
import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from samenav.data.episode import Episode
from samenav.data.readers import read_episodes
from samenav.sim.continuous import HouseSpace, from_habitat, to_habitat
from samenav.sim.continuous.habitat import (
    HabitatNavEnv,
    HabitatNotInstalled,
    HabitatWorld,
    agent_pose,
    habitat_pose,
    require_habitat_sim,
)
from samenav.sim.coords import habitat_heading, habitat_rotation
from samenav.world.house import House, Room


def test_import_guard_names_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "habitat_sim", None)  # as if it were not installed
    with pytest.raises(HabitatNotInstalled, match="needs the package 'habitat-sim', which is not installed"):
        require_habitat_sim()
    with pytest.raises(ImportError, match="habitat-sim"):
        HabitatWorld(lambda scan: None)


def test_coordinates_round_trip() -> None:
    assert list(from_habitat([1.0, 2.0, 3.0])) == [1.0, -3.0, 2.0]  # Habitat y up, -z forward; MatterSim z up
    assert to_habitat((1.0, -3.0, 2.0)) == [1.0, 2.0, 3.0]
    assert habitat_heading([0.0, 0.0, 0.0, 1.0]) == 0.0  # facing Habitat -z = MatterSim +y
    east = habitat_rotation(math.pi / 2)  # MatterSim heading 90 deg (clockwise from +y) faces +x
    assert habitat_heading(east) == pytest.approx(math.pi / 2, abs=1e-5)
    for heading in np.linspace(0, 2 * math.pi, 13)[:-1]:
        pos, rot = agent_pose(1.25, -2.5, 3.0, float(heading))
        x, y, z, h = habitat_pose(pos, rot)
        assert (x, y, z) == pytest.approx((1.25, -2.5, 3.0)) and h == pytest.approx(float(heading), abs=1e-5)


def test_vlnce_episode_file_converts(tmp_path: Path) -> None:
    """A Habitat R2R-CE file (no connectivity: a real scene) -> Episode with its Habitat geometry kept."""
    path = tmp_path / "R2R_CE" / "val_unseen" / "val_unseen.json.gz"
    path.parent.mkdir(parents=True)
    episode = {"episode_id": 7, "trajectory_id": 3, "scene_id": "mp3d/zsNo4HB9uLZ/zsNo4HB9uLZ.glb",
               "start_position": [1.0, 0.1, -2.0], "start_rotation": habitat_rotation(math.pi / 2),
               "goals": [{"position": [4.0, 0.1, -2.0], "radius": 3.0}], "info": {"geodesic_distance": 3.0},
               "instruction": {"instruction_text": "Walk east.", "instruction_tokens": []},
               "reference_path": [[1.0, 0.1, -2.0], [4.0, 0.1, -2.0]]}  # fmt: skip
    path.write_bytes(gzip.compress(json.dumps({"episodes": [episode], "instruction_vocab": {}}).encode()))
    (ep,) = read_episodes("r2r_ce", "val_unseen", tmp_path, annotations=path)
    assert ep.scan == "zsNo4HB9uLZ" and ep.instr_id == "7" and ep.start_vp == ""
    assert ep.heading == pytest.approx(math.pi / 2, abs=1e-5)
    assert list(from_habitat(ep.extra["start_position"])) == pytest.approx([1.0, 2.0, 0.1])
    assert ep.extra["goals"][0]["position"] == [4.0, 0.1, -2.0]


# --- a stand-in for habitat_sim over a hand-made room --------------------------------------------------------------


def room_space() -> HouseSpace:
    """Room 0..3 x 0..4 and room 3..6 x 0..4, a door at x = 3, y in [1.5, 2.5]."""
    walls = np.array([[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0], [3, 0, 3, 1.5], [3, 2.5, 3, 4]], float)
    rooms = [Room(0, 0, "living room", 0, 0, 3, 4), Room(1, 0, "bedroom", 3, 0, 6, 4)]
    pos = np.array([[1.5, 2.0, 1.5], [4.5, 2.0, 1.5]])
    house = House("room", 0, "val_unseen", 1, [0.0], rooms, [], [walls], ["a", "b"], pos, np.full(2, 1.5),
                  np.array([0, 1]), np.zeros(2, int), np.zeros(2), np.zeros((2, 2), bool), np.ones((2, 2), bool))
    return HouseSpace(house)


class FakePathfinder:
    """The navmesh of a ``HouseSpace``: the agent's centre keeps its radius from walls."""

    def __init__(self, space: HouseSpace) -> None:
        self.space = space

    def _floor_xy(self, p: np.ndarray) -> tuple[np.ndarray, int]:
        x, y, z = from_habitat(p)
        return np.array([x, y]), self.space.floor_of_z(z)

    def try_step(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        (a, f), (b, _) = self._floor_xy(start), self._floor_xy(end)
        xy, _ = self.space.slide(f, a, b - a)
        return np.array([xy[0], start[1], -xy[1]], np.float32)

    def try_step_no_sliding(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        (a, f), (b, _) = self._floor_xy(start), self._floor_xy(end)
        n = max(1, math.ceil(np.linalg.norm(b - a) / 0.05))
        pos = a
        for k in range(1, n + 1):
            nxt = a + (b - a) * k / n
            if not self.space._free_move(self.space.walls[f], pos, nxt):
                break
            pos = nxt
        return np.array([pos[0], start[1], -pos[1]], np.float32)

    def is_navigable(self, p: np.ndarray) -> bool:
        xy, f = self._floor_xy(p)
        return self.space.is_free(f, float(xy[0]), float(xy[1]))

    def distance_to_closest_obstacle(self, p: np.ndarray, max_search_radius: float) -> float:
        xy, f = self._floor_xy(p)
        return min(max_search_radius, float(self.space.clearance(f, xy[None])[0]) - self.space.agent_radius)


class FakeAgent:
    def __init__(self) -> None:
        self.state = types.SimpleNamespace(position=np.zeros(3), rotation=[0.0, 0.0, 0.0, 1.0])

    def get_state(self) -> types.SimpleNamespace:
        return self.state

    def set_state(self, state: types.SimpleNamespace) -> None:
        self.state = state


class FakeSim:
    """RGB views whose pixel value is the view's heading in 30 deg steps (so the test can check which was drawn)."""

    def __init__(self, space: HouseSpace) -> None:
        self.pathfinder = FakePathfinder(space)
        self.agent = FakeAgent()
        self.closed = False

    def get_agent(self, i: int) -> FakeAgent:
        return self.agent

    def get_sensor_observations(self) -> dict[str, np.ndarray]:
        k = round(habitat_heading(list(self.agent.state.rotation)) / (math.pi / 6)) % 12
        return {"rgb": np.full((4, 4, 4), k, dtype=np.uint8)}

    def close(self) -> None:
        self.closed = True


@pytest.fixture
def fake_habitat(monkeypatch: pytest.MonkeyPatch) -> types.ModuleType:
    module = types.ModuleType("habitat_sim")
    module.AgentState = lambda: types.SimpleNamespace(position=None, rotation=None)  # type: ignore[attr-defined]
    module.utils = types.SimpleNamespace(common=types.SimpleNamespace(quat_from_coeffs=list))  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "habitat_sim", module)
    return module


def encode(rgb: np.ndarray) -> np.ndarray:
    """One-hot of each view's pixel value: view k's feature says which heading was rendered for it."""
    return np.eye(12, dtype=np.float32)[rgb[:, 0, 0, 0].astype(int)]


def test_env_runs_through_the_simulator(fake_habitat: types.ModuleType) -> None:
    sims: list[FakeSim] = []

    def make_sim(scan: str) -> FakeSim:
        sims.append(FakeSim(room_space()))
        return sims[-1]

    world = HabitatWorld(make_sim)
    env = HabitatNavEnv(world, encode)
    start = [1.0, 0.0, -2.0]  # MatterSim (1, 2) in room A
    extra = {"start_position": start, "start_rotation": habitat_rotation(math.pi / 2)}
    ep = Episode(task="r2r_ce", instr_id="e", scan="room", start_vp="", heading=math.pi / 2, instruction="",
                 instr_encoding=(101, 102), extra=extra)
    (obs,) = env.reset([ep])
    np.testing.assert_array_equal(obs.view_feats, np.eye(12))  # view k rendered at absolute heading k * 30 deg
    assert obs.position[:2] == pytest.approx((1.0, 2.0)) and obs.position[2] == pytest.approx(1.25)
    assert obs.candidates and all(c.distance <= 3.1 for c in obs.candidates)
    east = min(obs.candidates, key=lambda c: abs(c.rel_heading))  # the agent faces +x, toward the door
    (obs,) = env.step([east.viewpoint])
    assert env.low_level_steps[0] > 0 and obs.viewpoint == east.viewpoint
    path = env.positions[0]
    assert path[0] == [1.0, 0.0, -2.0] and len(path) > 2 and all(p[1] == 0.0 for p in path)
    assert np.hypot(path[-1][0] - east.position[0], -path[-1][2] - east.position[1]) < 0.6
    xs = [from_habitat(p)[0] for p in path]
    assert max(xs) <= 6.0 - 0.1 + 1e-6 and min(xs) >= 0.1 - 1e-6  # the navmesh kept it inside the house
    assert agent_pose(env.states[0].x, env.states[0].y, 0.0, env.states[0].heading)[0] == path[-1]
    world.space("other")  # one scene open at a time
    assert sims[0].closed and len(sims) == 2
    with pytest.raises(NotImplementedError, match="habitat-lab's geodesic measures"):
        world.grid("room")
