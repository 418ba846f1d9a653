"""NavBatchEnv: observations, multi-hop teleports recorded edge by edge, trajectory validation."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from samenav.data.episode import Episode
from samenav.sim.env import NavBatchEnv, TrajectoryError, validate_trajectory
from samenav.sim.features import FeatureStore, ObjectStore
from samenav.sim.graph import Connectivity

PI = math.pi


def episode(scan: str, start: str, heading: float = 0.0, task: str = "r2r") -> Episode:
    return Episode(task=task, instr_id=f"{scan}_{start}", scan=scan, start_vp=start, heading=heading,
                   instruction="go", instr_encoding=(101, 102))  # fmt: skip


@pytest.fixture
def env(tmp_path, conn_dir):
    graphs = Connectivity.load(conn_dir)
    path = tmp_path / "views.hdf5"
    with h5py.File(path, "w") as f:
        for scan in graphs:
            for k, vp in enumerate(graphs[scan].viewpoints):
                f.create_dataset(f"{scan}_{vp}", data=np.full((36, 6), k, np.float32))
    return NavBatchEnv(graphs, FeatureStore(path, dim=4))


def test_reset_observation(env):
    (obs,) = env.reset([episode("house", "B", heading=0.2)])  # 0.2 rad snaps to heading 0 (discretised)
    assert obs.viewpoint == "B" and obs.heading == 0.0 and obs.elevation == 0.0
    assert obs.view_feats.shape == (36, 4) and (obs.view_feats == 1).all()
    assert obs.view_angles.shape == (36, 4)
    np.testing.assert_array_equal(obs.position, [0, 3, 0])
    cands = {c.viewpoint: c for c in obs.candidates}
    assert set(cands) == {"A", "C", "F"}
    assert (cands["C"].point_id, cands["A"].point_id, cands["F"].point_id) == (15, 18, 21)  # east, south, west
    assert cands["C"].rel_heading == pytest.approx(PI / 2) and cands["F"].rel_heading == pytest.approx(-PI / 2)
    assert cands["A"].rel_heading == pytest.approx(-PI)  # behind: wrapped to [-pi, pi)
    assert cands["C"].distance == 4.0
    np.testing.assert_array_equal(cands["F"].position, [-4, 3, 0])
    assert env.trajectories == [[["B", 0.0, 0.0]]]


def test_candidate_point_ids_in_every_direction(env):
    (obs,) = env.reset([episode("stairs", "S0", heading=PI / 2)])
    cands = {c.viewpoint: c for c in obs.candidates}
    # S1 north and steeply down, S2 east, S3 at 210 deg, S4 south and up (see tests/sim/test_geometry.py)
    assert {vp: c.point_id for vp, c in cands.items()} == {"S1": 0, "S2": 15, "S3": 19, "S4": 30}
    assert cands["S1"].rel_elevation == pytest.approx(math.atan2(-2, 0.5))
    assert cands["S2"].rel_heading == pytest.approx(0.0)  # the agent faces east
    assert [c.viewpoint for c in obs.candidates] == ["S1", "S2", "S3", "S4"]  # sorted by pointId


def test_multi_hop_step_records_every_edge_and_backtracks(env):
    env.reset([episode("house", "A"), episode("house", "C", heading=PI)])
    obs = env.step(["E", None])
    assert obs[0].viewpoint == "E" and obs[1].viewpoint == "C"
    # A->B north, B->C east, C->D north, D->E north: heading of the last traversed edge, elevation 0
    assert env.trajectories[0] == [["A", 0.0, 0.0], ["B", 0.0, 0.0], ["C", PI / 2, 0.0], ["D", 0.0, 0.0],
                                   ["E", 0.0, 0.0]]  # fmt: skip
    assert env.trajectories[1] == [["C", PI, 0.0]]  # None: stays, nothing recorded
    env.step(["F", "C"])  # backtrack E->D->C->B->F; a target equal to the current viewpoint is a no-op
    assert [x[0] for x in env.trajectories[0][5:]] == ["D", "C", "B", "F"]
    np.testing.assert_allclose([x[1] for x in env.trajectories[0][5:]], [PI, PI, 3 * PI / 2, 3 * PI / 2])
    assert env.trajectories[1] == [["C", PI, 0.0]]
    assert env.viewpoints == ["F", "C"]


def test_after_a_move_the_agent_faces_the_view_it_saw_the_target_in(env):
    # S1 is 2 m below S0 and 0.5 m north: seen in view 0 (heading 0, 30 deg down), so DUET's newEpisode puts the
    # agent there at heading 0, elevation -30 deg; angles are then relative to that view
    env.reset([episode("stairs", "S0", heading=PI / 2)])
    (obs,) = env.step(["S1"])
    assert env.trajectories[0][-1] == ["S1", 0.0, -PI / 6]
    assert (obs.heading, obs.elevation) == (0.0, -PI / 6)
    (back,) = obs.candidates  # S0 seen from S1: 2 m up, 0.5 m south
    assert back.viewpoint == "S0" and back.point_id == 30  # heading 180 deg, upper row
    assert back.rel_heading == pytest.approx(-PI) and back.rel_elevation == pytest.approx(math.atan2(2, 0.5) + PI / 6)
    np.testing.assert_allclose(obs.view_angles[0], [0, 1, 0, 1], atol=1e-7)  # view 0 is straight ahead now
    np.testing.assert_allclose(obs.view_angles[12], [0, 1, 0.5, math.sqrt(3) / 2], atol=1e-7)  # 30 deg above it
    env.step(["S0"])
    assert env.trajectories[0][-1] == ["S0", PI, PI / 6]  # S0 was in view 30 from S1


def test_stopped_elements_reuse_their_observation(env):
    first = env.reset([episode("house", "A")])
    assert env.step([None])[0] is first[0]


def test_exact_heading_mode(env):
    exact = NavBatchEnv(env.graphs, env.views, discrete_heading=False)
    exact.reset([episode("stairs", "S0", heading=0.2)])
    assert exact.trajectories[0][0][1] == 0.2
    exact.step(["S3"])
    assert exact.trajectories[0][1][1] == pytest.approx(math.radians(210))


def test_objects_keyed_by_task(tmp_path, env):
    path = tmp_path / "obj.hdf5"
    with h5py.File(path, "w") as f:
        d = f.create_dataset("house_A", data=np.ones((2, 3), np.float32))
        d.attrs["directions"] = [[PI / 2, 0.0], [PI, 0.0]]
        d.attrs["sizes"] = [[64, 48], [64, 48]]
        d.attrs["obj_ids"] = [5, 6]
    objenv = NavBatchEnv(env.graphs, env.views, objects={"reverie": ObjectStore(path)})
    rev, r2r = objenv.reset([episode("house", "A", task="reverie"), episode("house", "A")])
    assert rev.obj_ids == ("5", "6") and rev.obj_feats.shape == (2, 3) and rev.obj_boxes.shape == (2, 3)
    np.testing.assert_allclose(rev.obj_angles[0], [1, 0, 0, 1], atol=1e-6)  # 90 deg right of heading 0
    assert r2r.obj_feats is None and r2r.obj_ids == ()


def test_bad_episodes_and_targets(env):
    with pytest.raises(KeyError, match="'Z' is not in scan house"):
        env.reset([episode("house", "Z")])
    with pytest.raises(KeyError, match="scan 'mars'"):
        env.reset([episode("mars", "A")])
    env.reset([episode("house", "A"), episode("house", "C")])
    with pytest.raises(ValueError, match=r"element 1 \(episode house_C\): target viewpoint 'G' is unreachable"):
        env.step(["B", "G"])
    with pytest.raises(KeyError, match=r"element 0 \(episode house_A\): target viewpoint 'Z' is not in scan house"):
        env.step(["Z", "D"])
    with pytest.raises(KeyError, match="'X' is not in scan house"):  # excluded viewpoints are no nodes
        env.step([None, "X"])
    # a rejected step moves nobody: every target is checked first
    assert env.viewpoints == ["A", "C"] and env.trajectories == [[["A", 0.0, 0.0]], [["C", 0.0, 0.0]]]
    with pytest.raises(ValueError, match="1 targets for a batch of 2"):
        env.step(["B"])


def test_validate_trajectory(conn_dir):
    g = Connectivity.load(conn_dir)["house"]
    assert validate_trajectory(g, [["A", 0, 0], ["A", 1.0, 0], ["B", 0, 0]], start="A") == ["A", "A", "B"]
    assert validate_trajectory(g, ["A", ["B", "C"], [], ["D"]]) == ["A", "B", "C", "D"]  # DUET per-step segments
    with pytest.raises(TrajectoryError, match="step 1: viewpoint 'Q' is not in scan house"):
        validate_trajectory(g, [["A", 0, 0], ["Q", 0, 0]])
    with pytest.raises(TrajectoryError, match=r"step 2: 'B' -> 'D' is not an edge.*non-adjacent jump"):
        validate_trajectory(g, [["A", 0, 0], ["B", 0, 0], ["D", 0, 0]])
    with pytest.raises(TrajectoryError, match="not at the episode start 'B'"):
        validate_trajectory(g, [["A", 0, 0]], start="B")
    with pytest.raises(TrajectoryError, match="empty"):
        validate_trajectory(g, [])
    with pytest.raises(TrajectoryError, match="step 0: expected"):
        validate_trajectory(g, [[1, 2, 3]])
