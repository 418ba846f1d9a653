"""The learned waypoint predictor: heat-map targets on a hand-built room, the waypoint metrics, the checkpoint's
observation size, the env running on it, and the training command end to end (slow)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from samenav.sim.continuous import ContinuousNavEnv, HouseSpace, WaypointConfig
from samenav.sim.continuous.waypoint_model import (
    LearnedPredictor,
    ModelConfig,
    ObservationSize,
    TargetConfig,
    WaypointNet,
    heatmap_loss,
    navigable_targets,
    target_heatmap,
    waypoint_metrics,
)
from samenav.sim.continuous.waypoints import RayCastPredictor, free_cells, heatmap, nms, predict_waypoints
from samenav.world.house import House, Room

# Two rooms 4 x 4 m side by side, no door: the agent at A (1, 2); B 2 m east and E 1.6 m north are in reach,
# C (0.3 m) is where the agent already is, D is behind the wall x = 4, F is 3.5 m away (beyond the 3 m reach).
VPS = {"A": (1.0, 2.0), "B": (3.0, 2.0), "C": (1.3, 2.0), "D": (6.0, 2.0), "E": (1.0, 3.6), "F": (3.5, 0.3)}


def hand_room() -> HouseSpace:
    walls = np.array([[0, 0, 8, 0], [8, 0, 8, 4], [8, 4, 0, 4], [0, 4, 0, 0], [4, 0, 4, 4]], dtype=float)
    rooms = [Room(0, 0, "living room", 0, 0, 4, 4), Room(1, 0, "bedroom", 4, 0, 8, 4)]
    n = len(VPS)
    pos = np.array([[x, y, 1.5] for x, y in VPS.values()])
    house = House("room", 0, "train", 1, [0.0], rooms, [], [walls], list(VPS), pos, np.full(n, 1.5),
                  np.array([0, 0, 0, 1, 0, 0]), np.zeros(n, int), np.zeros(n), np.zeros((n, n), bool),
                  np.ones((n, n), bool))  # fmt: skip
    return HouseSpace(house)


def test_targets_on_a_hand_built_room() -> None:
    space, cfg = hand_room(), WaypointConfig()
    xy = np.array(VPS["A"])
    targets = navigable_targets(space, 0, xy, cfg)
    assert sorted(map(tuple, targets.round(3).tolist())) == sorted([VPS["B"], VPS["E"]])
    heat = target_heatmap(xy, targets, cfg)
    assert heat.shape == (120, 12) and heat.max() == pytest.approx(1.0)
    assert heat[30, 7] == pytest.approx(1.0)  # B: heading 90 deg = bin 30, 2.0 m = bin 7 ((7 + 1) * 0.25)
    assert heat[0, 5] == pytest.approx(heat[0, 6], rel=0.3) and heat[0, 5] > 0.8  # E: 1.6 m, between bins 5 and 6
    assert heat[60, :].max() < 1e-3 and heat[90, :].max() < 1e-3  # nothing south or west
    one = target_heatmap(xy, targets[:1], cfg, TargetConfig(sigma_angle=1.0))
    assert one[(np.argmax(one) // 12 + 3) % 120].max() < 0.02  # a narrower Gaussian in angle
    assert not target_heatmap(xy, np.zeros((0, 2)), cfg).any()
    # from the far room only its own viewpoint is close: D sees nothing of room A through the wall
    assert len(navigable_targets(space, 0, np.array(VPS["D"]), cfg)) == 0


def test_waypoint_metrics_of_hand_made_predictions() -> None:
    space, cfg = hand_room(), WaypointConfig()
    xy = np.array(VPS["A"])
    targets = navigable_targets(space, 0, xy, cfg)
    free, _ = free_cells(space, 0, xy, cfg)
    exact = waypoint_metrics([(30, 7)], xy, targets, free, cfg)
    assert exact["delta"] == -1.0 and exact["open"] == 1.0
    assert exact["hausdorff"] == pytest.approx(np.hypot(2.0, 1.6), abs=1e-6)  # E's nearest prediction is B
    assert exact["chamfer"] == pytest.approx(0.5 * (0.0 + np.hypot(2.0, 1.6) / 2), abs=1e-6)
    walled = waypoint_metrics([(30, 11)], xy, targets, free, cfg)  # 3.0 m east: through the wall x = 4
    assert walled["open"] == 0.0
    none = waypoint_metrics([], xy, targets, free, cfg)
    assert none["delta"] == -2.0 and math.isnan(none["chamfer"]) and math.isnan(none["open"])


def test_loss_prefers_the_target() -> None:
    cfg = WaypointConfig()
    xy = np.array(VPS["A"])
    target = torch.as_tensor(target_heatmap(xy, navigable_targets(hand_room(), 0, xy, cfg), cfg))[None].float()
    good, bad = target * 10, torch.roll(target, 60, dims=1) * 10
    assert heatmap_loss(good, target) < heatmap_loss(torch.zeros_like(target), target) < heatmap_loss(bad, target)


def test_raycast_predictor_is_the_old_function() -> None:
    space, cfg = hand_room(), WaypointConfig()
    xy = np.array(VPS["A"])
    assert RayCastPredictor(cfg).predict(space, 0, xy) == predict_waypoints(space, 0, xy, cfg)
    assert [(round(w.heading / math.radians(3)) % 120, round(w.distance / 0.25) - 1)
            for w in predict_waypoints(space, 0, xy, cfg)] == nms(heatmap(space, 0, xy, cfg), cfg)  # fmt: skip


def test_checkpoint_carries_its_observation_size(tmp_path: Path) -> None:
    torch.manual_seed(0)
    size = ObservationSize(feature_dim=8)
    predictor = LearnedPredictor(WaypointNet(size, ModelConfig(channels=8, layers=2, kernel=5)))
    path = predictor.save(tmp_path / "waypoints.pt")
    space, xy = hand_room(), np.array(VPS["A"])
    views = np.random.default_rng(0).normal(size=(36, 8)).astype(np.float32)
    again = LearnedPredictor.load(path, feature_dim=8)
    np.testing.assert_allclose(again.heat(space, 0, xy, views), predictor.heat(space, 0, xy, views), atol=1e-6)
    heat = again.heat(space, 0, xy, views)
    assert heat.shape == (120, 12) and heat.max() == pytest.approx(1.0) and heat.min() > 0.0
    with pytest.raises(ValueError, match=r"another observation size \(feature_dim: checkpoint 8 vs observation 16"):
        LearnedPredictor.load(path, feature_dim=16)
    with pytest.raises(ValueError, match="num_angles: checkpoint 120 vs observation 60"):
        LearnedPredictor.load(path, cfg=WaypointConfig(num_angles=60))
    with pytest.raises(ValueError, match="12 views of 8 features"):
        again.heat(space, 0, xy, views[:, :4])
    torch.save({"state_dict": {}}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a waypoint predictor checkpoint"):
        LearnedPredictor.load(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError, match=r"nowhere\.pt"):
        LearnedPredictor.load(tmp_path / "nowhere.pt")


def test_env_runs_on_the_learned_predictor(tiny_world: Path) -> None:
    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.sim.features import FeatureStore
    from samenav.sim.graph import Connectivity

    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    views = FeatureStore(layout.path("view_features"))
    torch.manual_seed(0)
    predictor = LearnedPredictor(WaypointNet(ObservationSize.of(WaypointConfig(), views.feature_dim)))
    from samenav.world.source import continuous_world

    env = ContinuousNavEnv(continuous_world(tiny_world, graphs), views, predictor=predictor)
    eps = read_episodes("r2r_ce", "val_unseen", layout, graphs=graphs)[:2]
    obs = env.reset(eps)
    assert all(1 <= len(o.candidates) <= 5 for o in obs)
    obs = env.step([obs[0].candidates[0].viewpoint, None])
    assert env.low_level_steps[0] > 0 and env.low_level_steps[1] == 0


@pytest.mark.slow
def test_train_waypoints_command(tmp_path: Path, tiny_world: Path) -> None:
    """A few steps on the tiny world: the run folder gets the weights, a CSV log and the comparison."""
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "samenav.train.waypoints", f"world.dir={tiny_world}", "max_steps=3",
           "samples.jitter_per_viewpoint=0", "evaluate.max_episodes=4", "trainer.log_every_n_steps=1",
           f"hydra.run.dir={run}"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads((run / "metrics.json").read_text())
    for name in ("raycast", "learned"):
        assert set(metrics[f"waypoints/{name}"]) >= {"abs_delta", "open", "chamfer", "hausdorff"}
        assert 0.0 <= metrics["r2r_ce"][f"{name}/reference_follower"]["sr"] <= 100.0
    assert metrics["held_out_loss"] > 0 and (run / "waypoints.pt").is_file() and (run / "csv" / "metrics.csv").is_file()
    LearnedPredictor.load(run / "waypoints.pt")
    bad = subprocess.run([*cmd[:3], "max_steps=0", f"world.dir={tiny_world}", f"hydra.run.dir={tmp_path / 'bad'}"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert bad.returncode == 2 and "max_steps" in bad.stderr
