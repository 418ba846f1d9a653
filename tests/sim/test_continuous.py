"""The continuous environment (R2R-CE): motion and collisions on a hand-made two-floor house with a door and
stairs, the waypoint predictor, the batched env and the zero-shot discrete policy on the tiny world, and the
metrics of hand-made paths."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from samenav.data.episode import Episode
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.metrics.continuous import evaluate_continuous, score_path
from samenav.metrics.evaluate import SubmissionError, metric_keys
from samenav.sim.continuous import (
    FORWARD,
    FORWARD_STEP,
    STOP,
    TURN_ANGLE,
    TURN_LEFT,
    TURN_RIGHT,
    AgentState,
    ContinuousNavEnv,
    ContinuousWorld,
    HouseSpace,
    WaypointConfig,
    add_positions,
    go_to,
    heatmap,
    predict_waypoints,
    to_habitat,
)
from samenav.sim.continuous.oracle import follow_reference
from samenav.sim.continuous.space import segment_distances
from samenav.sim.env import Candidate, Observation
from samenav.sim.features import FeatureStore
from samenav.sim.graph import Connectivity
from samenav.sim.walls import segments_cross
from samenav.world.house import House, Room
from samenav.world.source import continuous_world

# --- a hand-made house -----------------------------------------------------------------------------------------
# Two identical floors 3 m apart: room A (0..3 x 0..4) and a stair room S (3..6 x 0..4), a door in the wall x = 3
# at y in [1.5, 2.5]. The one flight's stair pad is the disc of radius 0.45 around S's centre (4.5, 2).


def _walls() -> np.ndarray:
    return np.array([
        [0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0],  # outline
        [3, 0, 3, 1.5], [3, 2.5, 3, 4],  # the dividing wall, door gap y in [1.5, 2.5]
    ], dtype=float)  # fmt: skip


def box_space() -> HouseSpace:
    rooms = [Room(0, 0, "living room", 0, 0, 3, 4), Room(1, 0, "stairs", 3, 0, 6, 4),
             Room(2, 1, "bedroom", 0, 0, 3, 4), Room(3, 1, "stairs", 3, 0, 6, 4)]  # fmt: skip
    pos = np.array([[1.5, 2.0, 1.5], [4.5, 3.2, 1.5], [1.5, 2.0, 4.5], [4.5, 3.2, 4.5]])
    n = len(pos)
    house = House("box", 0, "train", 2, [0.0, 3.0], rooms, [], [_walls(), _walls()], ["a0", "s0", "a1", "s1"], pos,
                  np.full(n, 1.5), np.array([0, 1, 2, 3]), np.array([0, 0, 1, 1]), np.zeros(n),
                  np.zeros((n, n), bool), np.ones((n, n), bool))  # fmt: skip
    return HouseSpace(house, agent_radius=0.1)


@pytest.fixture(scope="module")
def box() -> HouseSpace:
    return box_space()


def walk(space: HouseSpace, state: AgentState, actions: list[int]) -> list[AgentState]:
    states = [state]
    for a in actions:
        state, _ = space.step(state, a)
        states.append(state)
    return states


def test_turns_are_15_degrees_and_wrap(box: HouseSpace) -> None:
    s = AgentState(1.5, 2.0, 0, 0.0)
    right, _ = box.step(s, TURN_RIGHT)
    left, _ = box.step(s, TURN_LEFT)
    assert right.heading == pytest.approx(TURN_ANGLE) and pytest.approx(math.radians(15)) == TURN_ANGLE
    assert left.heading == pytest.approx(2 * math.pi - TURN_ANGLE)
    full = walk(box, s, [TURN_RIGHT] * 24)[-1]
    assert math.cos(full.heading) == pytest.approx(1.0) and (full.x, full.y) == (s.x, s.y)
    assert walk(box, s, [TURN_LEFT, TURN_RIGHT])[-1].heading == pytest.approx(0.0, abs=1e-12)
    assert box.step(s, STOP) == (s, False)
    with pytest.raises(ValueError, match="unknown action"):
        box.step(s, 7)


def test_forward_moves_a_quarter_metre_along_the_heading(box: HouseSpace) -> None:
    north, hit = box.step(AgentState(1.5, 2.0, 0, 0.0), FORWARD)  # heading 0 faces +y
    east, _ = box.step(AgentState(1.5, 2.0, 0, math.pi / 2), FORWARD)  # 90 deg (turning right) faces +x
    assert not hit
    assert (north.x, north.y) == pytest.approx((1.5, 2.0 + FORWARD_STEP))
    assert (east.x, east.y) == pytest.approx((1.5 + FORWARD_STEP, 2.0))


def test_walking_into_a_wall_stops_at_the_agent_radius(box: HouseSpace) -> None:
    states = walk(box, AgentState(1.5, 2.0, 0, 0.0), [FORWARD] * 20)
    assert states[-1].y == pytest.approx(4.0 - box.agent_radius, abs=0.051)
    assert all(s.y <= 4.0 - box.agent_radius + 1e-9 for s in states)
    _, hit = box.step(states[-1], FORWARD)
    assert hit


def test_sliding_along_a_wall(box: HouseSpace) -> None:
    # 45 deg into the top wall of room A: the agent slides along it (+x) until the corner with the dividing wall
    states = walk(box, AgentState(0.6, 3.3, 0, math.radians(45)), [FORWARD] * 14)
    ys = [s.y for s in states]
    assert max(ys) <= 4.0 - box.agent_radius + 1e-9
    along = [s.x for s in states if s.y > 3.85]
    assert len(along) >= 3 and along[-1] - along[0] > 0.4  # kept moving along the wall after touching it
    assert states[-1].x <= 3.0 - box.agent_radius + 1e-9  # ... and stopped at the corner


def test_doors_are_gaps_and_stairs_change_floor(box: HouseSpace) -> None:
    s = AgentState(1.5, 2.0, 0, math.pi / 2)
    states = walk(box, s, [FORWARD] * 10)  # x 1.5 -> 4.0, through the door
    assert states[-1].x == pytest.approx(4.0) and states[-1].floor == 0
    states = walk(box, states[-1], [FORWARD])  # enters the pad (x > 4.05): up to floor 1
    assert states[-1].floor == 1
    states = walk(box, states[-1], [FORWARD] * 4)  # leaves the pad on floor 1: no re-trigger while inside
    assert states[-1].floor == 1 and states[-1].x == pytest.approx(5.25)
    states = walk(box, states[-1], [TURN_LEFT] * 12 + [FORWARD] * 2)  # back into the pad: down again
    assert states[-1].floor == 0


def test_no_sequence_of_actions_passes_through_a_wall(box: HouseSpace) -> None:
    rng = np.random.default_rng(0)
    state = AgentState(1.5, 2.0, 0, 0.0)
    for a in rng.choice([FORWARD, FORWARD, FORWARD, TURN_LEFT, TURN_RIGHT], size=600).tolist():
        new, _ = box.step(state, a)
        if new.floor == state.floor:
            walls = box.walls[state.floor]
            assert not segments_cross(state.xy[None], new.xy[None], walls).any()
        assert segment_distances(new.xy[None], box.walls[new.floor]).min() >= box.agent_radius - 1e-9
        state = new


def test_controller_drives_to_a_point_in_another_room(box: HouseSpace) -> None:
    start = AgentState(1.5, 3.0, 0, math.pi)
    res = go_to(box, start, 2.6, 2.0, budget=100)  # straight to just before the door
    assert res.status == "arrived" and math.hypot(res.state.x - 2.6, res.state.y - 2.0) < 0.15
    blocked = go_to(box, res.state, 3.5, 3.5, budget=100)  # behind the dividing wall: the walk ends blocked
    assert blocked.status in ("blocked", "stuck") and blocked.state.x < 3.0
    budget = go_to(box, start, 2.6, 2.0, budget=3)
    assert budget.status == "budget" and budget.steps == 3


def test_geodesic_goes_through_the_door_and_up_the_stairs(box: HouseSpace) -> None:
    grid = ContinuousWorld.from_spaces([box]).grid("box")
    assert grid.distance((0.5, 3.0, 0), (2.5, 1.0, 0)) == pytest.approx(math.hypot(2, 2))  # in sight: exact
    around = grid.distance((1.5, 0.5, 0), (4.5, 0.5, 0))
    assert 3.6 < around < 4.0  # via the door jamb (3, 1.5) (~3.75 m), not the straight 3.0 m through the wall
    assert around == pytest.approx(grid.distance((4.5, 0.5, 0), (1.5, 0.5, 0)), rel=0.02)
    upstairs = grid.distance((1.5, 2.0, 0), (1.5, 2.0, 1))  # to the pad, up one floor height, back
    assert upstairs == pytest.approx(3.0 + 3.0 + 3.0, abs=0.3)


# --- metrics of hand-made paths -------------------------------------------------------------------------------


def _episode(start: tuple[float, float], goal: tuple[float, float], ref: list[tuple[float, float]]) -> Episode:
    hab = [to_habitat((x, y, 0.0)) for x, y in ref]
    extra = {"start_position": to_habitat((*start, 0.0)), "reference_path": hab,
             "goals": ({"position": to_habitat((*goal, 0.0)), "radius": 3.0},)}  # fmt: skip
    return Episode(task="r2r_ce", instr_id="e1", scan="box", start_vp="", heading=0.0, instruction="",
                   instr_encoding=(101, 102), extra=extra)  # fmt: skip


def _line(points: list[tuple[float, float]], step: float = 0.25) -> list[list[float]]:
    out = [to_habitat((*points[0], 0.0))]
    for a, b in itertools.pairwise(points):
        n = max(1, math.ceil(math.dist(a, b) / step))
        out += [to_habitat((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n, 0.0)) for k in range(1, n + 1)]
    return out


def test_metrics_of_hand_made_paths(box: HouseSpace) -> None:
    world = ContinuousWorld.from_spaces([box])
    ref = [(1.5, 0.5), (3.0, 2.0), (4.5, 0.5)]
    ep = _episode(ref[0], ref[-1], ref)
    shortest = world.grid("box").distance((1.5, 0.5, 0), (4.5, 0.5, 0))

    along = score_path(world, ep, _line(ref))  # exactly the reference
    assert along["ne"] == pytest.approx(0.0, abs=1e-9) and along["sr"] == 1.0 and along["osr"] == 1.0
    assert along["tl"] == pytest.approx(2 * math.hypot(1.5, 1.5))
    assert along["spl"] == pytest.approx(shortest / along["tl"])
    assert along["ndtw"] > 0.97 and along["sdtw"] == along["ndtw"]

    stay = score_path(world, ep, _line(ref[:1]))
    assert stay["tl"] == 0.0 and stay["ne"] == pytest.approx(shortest) and stay["sr"] == stay["spl"] == 0.0

    near = score_path(world, ep, _line([ref[0], (3.0, 2.0), (4.5, 2.0)]))  # ends 1.5 m (in sight) from the goal
    assert near["ne"] == pytest.approx(1.5) and near["sr"] == 1.0 and near["ndtw"] < along["ndtw"]

    wrong = score_path(world, ep, _line([ref[0], (1.5, 3.8)]))  # up room A instead of through the door
    assert wrong["sr"] == 0.0 and wrong["ne"] > 3.0 and wrong["ndtw"] < near["ndtw"]

    metrics = evaluate_continuous([ep], [{"instr_id": "e1", "positions": _line(ref)}], world)
    assert metrics["sr"] == 100.0 and metrics["num_episodes"] == 1 and metrics["missing"] == 0
    assert tuple(k for k in metrics if k not in ("num_episodes", "missing")) == metric_keys("r2r_ce")
    missing = evaluate_continuous([ep], [], world)
    assert missing["sr"] == 0.0 and missing["missing"] == 1 and missing["ne"] == pytest.approx(shortest)
    with pytest.raises(SubmissionError, match="positions"):
        evaluate_continuous([ep], [{"instr_id": "e1", "trajectory": []}], world)
    with pytest.raises(SubmissionError, match="unknown instr_id"):
        evaluate_continuous([ep], [{"instr_id": "x", "positions": _line(ref)}], world)


# --- the tiny world ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ce(tiny_world: Path) -> tuple[DataLayout, Connectivity, ContinuousWorld, FeatureStore]:
    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    return layout, graphs, continuous_world(tiny_world, graphs), FeatureStore(layout.path("view_features"))


def ce_episodes(ce, splits: tuple[str, ...] = ("val_seen", "val_unseen")) -> list[Episode]:
    layout, graphs, _, _ = ce
    return [ep for s in splits for ep in read_episodes("r2r_ce", s, layout, graphs=graphs)]


def test_waypoints_lie_in_free_space_in_sight(ce) -> None:
    _, graphs, world, _ = ce
    cfg = WaypointConfig()
    scan = sorted(graphs.scans)[0]
    space = world.space(scan)
    for v in range(0, len(space.vp_ids), 3):
        xy, floor = space.vp_xy[v], int(space.vp_floor[v])
        heat = heatmap(space, floor, xy, cfg)
        assert heat.shape == (120, 12) and heat.min() >= 0.0
        depth = space.depth(floor, xy, np.arange(120) * math.radians(3), cfg.max_depth)
        beyond = (np.arange(1, 13) * 0.25)[None, :] > depth[:, None]
        assert not heat[beyond].any()  # nothing behind a wall
        wps = [w for w in predict_waypoints(space, floor, xy, cfg) if not w.stairs]
        assert 1 <= len(wps) <= cfg.max_waypoints
        pts = np.array([[w.x, w.y] for w in wps])
        assert space.line_of_sight(floor, np.repeat(xy[None], len(wps), 0), pts).all()
        assert (space.clearance(floor, pts) >= cfg.clearance - 0.06).all()
        assert all(0.25 <= w.distance <= 3.0 for w in wps)
        gaps = [abs((a.heading - b.heading + math.pi) % (2 * math.pi) - math.pi)
                for a in wps for b in wps if a is not b]  # fmt: skip
        assert min(gaps, default=math.pi) >= math.radians(3 * cfg.nms_window) - 1e-9  # NMS spreads them


def test_stairs_are_offered_as_a_waypoint(ce) -> None:
    _, graphs, world, _ = ce
    space = next(world.space(s) for s in graphs.scans if world.space(s).flights)
    flight = space.flights[0]
    room = next(r for r in space.house.rooms if r.rtype == "stairs" and r.floor == flight.lower)
    xy = np.array([flight.center[0], room.y0 + 0.6 if flight.center[1] > room.y0 + 1.5 else room.y1 - 0.6])
    stairs = [w for w in predict_waypoints(space, flight.lower, xy) if w.stairs]
    assert len(stairs) == 1 and stairs[0].floor == flight.lower + 1
    res = go_to(space, AgentState(xy[0], xy[1], flight.lower, 0.0), stairs[0].x, stairs[0].y, budget=60)
    assert res.state.floor == flight.lower + 1


def test_env_observations_follow_the_discrete_contract(ce) -> None:
    _, _, world, views = ce
    eps = ce_episodes(ce)[:3]
    env = ContinuousNavEnv(world, views, max_low_level_steps=40)
    obs = env.reset(eps)
    assert len(obs) == 3 and env.trajectories[0] == [["start", eps[0].heading % (2 * math.pi), 0.0]]
    for o in obs:
        assert isinstance(o, Observation) and o.viewpoint == "start"
        assert o.view_feats.shape == (12, views.feature_dim) and o.view_angles.shape == (12, 4)
        assert o.candidates and all(isinstance(c, Candidate) for c in o.candidates)
        for c in o.candidates:
            assert c.viewpoint.startswith("wp_0_") and 0 <= c.point_id < 12
            assert -math.pi <= c.rel_heading < math.pi and c.distance <= 3.1
            heading = math.atan2(c.position[0] - o.position[0], c.position[1] - o.position[1])
            assert abs((heading - c.point_id * math.pi / 6 + math.pi) % (2 * math.pi) - math.pi) <= math.pi / 12 + 1e-9
    first = obs[0].candidates[0]
    obs = env.step([first.viewpoint, None, None])
    assert obs[0].viewpoint == first.viewpoint and env.trajectories[0][-1][0] == first.viewpoint
    assert np.hypot(*(obs[0].position[:2] - first.position[:2])) < 0.6
    assert len(env.trajectories[1]) == 1 and env.low_level_steps[1] == 0
    obs = env.step(["start", None, None])  # back along the map
    assert obs[0].viewpoint == "start"
    for _ in range(6):  # the low-level budget caps the episode
        obs = env.step([obs[0].candidates[-1].viewpoint, None, None])
    assert env.low_level_steps[0] <= 40
    with pytest.raises(KeyError, match="not a node of its map"):
        env.step(["nowhere", None, None])
    entries = add_positions(env, [{"instr_id": ep.instr_id, "trajectory": t} for ep, t in zip(eps, env.trajectories)])
    assert entries[0]["positions"][0] == list(eps[0].extra["start_position"])
    assert len(entries[0]["positions"]) > 1 and len(entries[1]["positions"]) == 1


def test_reference_follower_mostly_succeeds(ce) -> None:
    _, _, world, views = ce
    eps = ce_episodes(ce)[::3]  # the three instructions of a path share its geometry
    env = ContinuousNavEnv(world, views)
    entries = [e for lo in range(0, len(eps), 8) for e in follow_reference(env, eps[lo : lo + 8])]
    metrics = evaluate_continuous(eps, entries, world)
    assert metrics["num_episodes"] == len(eps) >= 4
    assert metrics["sr"] >= 75.0 and metrics["ndtw"] >= 60.0, metrics
    stay = evaluate_continuous(eps, [], world)
    assert stay["sr"] < metrics["sr"] and stay["ne"] > metrics["ne"]


def test_discrete_policy_runs_zero_shot(ce) -> None:
    from samenav.agent.rollout import rollout
    from samenav.models import build_policy

    _, _, world, views = ce
    eps = ce_episodes(ce, ("val_unseen",))[:4]
    env = ContinuousNavEnv(world, views)
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=views.feature_dim).eval()
    out = rollout(policy, env, eps, mode="argmax", graphs=env.graphs)
    assert out.num_steps <= 20 and len(out.trajectories) == len(eps)
    entries = add_positions(env, [{"instr_id": ep.instr_id, "trajectory": t} for ep, t in zip(eps, out.trajectories)])
    metrics = evaluate_continuous(eps, entries, world)
    assert metrics["num_episodes"] == len(eps) and metrics["missing"] == 0
    assert all(0.0 <= metrics[k] <= 100.0 for k in ("sr", "osr", "spl", "ndtw"))
    assert all(n <= env.max_low_level_steps for n in env.low_level_steps)


def test_bad_input_is_named(ce, tmp_path: Path) -> None:
    _, _, world, views = ce
    with pytest.raises(FileNotFoundError, match=r"world\.json.*generated world"):
        continuous_world(tmp_path)
    ep = ce_episodes(ce)[0]
    with pytest.raises(KeyError, match="start_position"):
        world.start_state(Episode(task="r2r_ce", instr_id="x", scan=ep.scan, start_vp="", heading=0.0,
                                  instruction="", instr_encoding=(101, 102)))  # fmt: skip
    with pytest.raises(ValueError, match="num_views"):
        ContinuousNavEnv(world, views, num_views=24)
    with pytest.raises(KeyError, match="in-memory world"):
        ContinuousWorld.from_spaces([box_space()]).space(ep.scan)


def test_graph_episodes_run_in_continuous_space(ce) -> None:
    """ObjectNav (a graph task) zero-shot in continuous space: start under the start viewpoint, any goal counts."""
    layout, graphs, world, views = ce
    eps = read_episodes("objnav", "val_unseen", layout, graphs=graphs)[:3]
    env = ContinuousNavEnv(world, views)
    obs = env.reset(eps)
    for ep, o in zip(eps, obs):
        x, y, _ = world.viewpoint_point(ep.scan, ep.start_vp)
        assert (o.position[0], o.position[1]) == pytest.approx((x, y))
    entries = follow_reference(env, eps, max_steps=30)
    metrics = evaluate_continuous(eps, entries, world)
    assert metrics["num_episodes"] == 3 and metrics["osr"] >= metrics["sr"] > 0.0
    ep = eps[0]
    goal = world.goal_points(ep)[-1]
    at_goal = score_path(world, ep, [to_habitat((goal[0], goal[1], world.space(ep.scan).floor_z[goal[2]]))])
    assert at_goal["ne"] == pytest.approx(0.0, abs=0.15) and at_goal["sr"] == 1.0  # any goal viewpoint counts
