"""Expert actions on the hand-made graph of conftest.py, worked out by hand."""

from __future__ import annotations

import numpy as np
import torch

from samenav.agent.batching import batch_observations
from samenav.agent.expert import IGNORE_INDEX, Expert, expert_targets, goal_viewpoints
from samenav.agent.graph_memory import GraphMemory
from samenav.models.inputs import PanoramaState


def observe(env, memory, targets=None):
    obs = env.step(targets) if targets else env.obs
    batch = batch_observations(obs)
    pano = PanoramaState(torch.zeros(len(obs), 36, 4), torch.ones(len(obs), 36, dtype=torch.bool), 36)
    memory.update(batch, pano)


def start(env, graphs, episodes):
    env.obs = env.reset(episodes)
    memory = GraphMemory([graphs[e.scan] for e in episodes])
    observe(env, memory)
    return memory


def test_spl_expert_to_one_goal(toy_env, toy_graphs, toy_episode):
    # map after A: [A, B, E]; B costs 2 + 2, E costs 2 + 6
    ep = toy_episode("s1", ("A", "B", "D"))
    memory = start(toy_env, toy_graphs, [ep])
    expert = Expert([toy_graphs["s1"]], [goal_viewpoints(ep)])
    assert expert.spl(memory).tolist() == [2]
    observe(toy_env, memory, ["B"])  # map [A, B, E, D, C]: D is token 4
    assert expert.spl(memory).tolist() == [4]
    observe(toy_env, memory, ["D"])
    assert expert.spl(memory).tolist() == [0]
    assert expert.spl(memory, active=np.array([False])).tolist() == [IGNORE_INDEX]


def test_nearest_goal_counts_for_goal_sets(toy_env, toy_graphs, toy_episode):
    # goals {C, E}: from A, E costs 2 + 0 and B costs 2 + min(d(B, C) = 2.06, d(B, E) = 4)
    ep = toy_episode("s1", ("A", "B", "C"), task="objnav", goal_vps=("C", "E"))
    assert goal_viewpoints(ep) == ("C", "E")
    assert goal_viewpoints(toy_episode("s1", ("A", "B", "C"), goal_vps=("C", "E"))) == ("C",)  # R2R: path end
    memory = start(toy_env, toy_graphs, [ep])
    assert expert_targets(memory, [toy_graphs["s1"]], [goal_viewpoints(ep)]).tolist() == [3]


def test_reference_path_teacher_backtracks(toy_env, toy_graphs, toy_episode):
    # the path A B A E loops back: at B the next unvisited path viewpoint is E, a multi-hop move through A
    ep = toy_episode("s1", ("A", "B", "A", "E"))
    memory = start(toy_env, toy_graphs, [ep])
    expert = Expert([toy_graphs["s1"]], [goal_viewpoints(ep)])
    assert expert.follow_path(memory, [ep.path]).tolist() == [2]
    observe(toy_env, memory, ["B"])
    assert expert.follow_path(memory, [ep.path]).tolist() == [3]
    observe(toy_env, memory, ["E"])
    assert [p[0] for p in toy_env.trajectories[0]] == ["A", "B", "A", "E"]
    assert expert.follow_path(memory, [ep.path]).tolist() == [0]


def test_no_frontier_and_no_goal_give_no_label(toy_env, toy_graphs, toy_episode):
    # line P0 - P1 - P2 walked to the end with the goal left behind: nothing unvisited to aim for
    ep = toy_episode("s2", ("P0", "P1", "P2"))
    eps = [ep, toy_episode("s2", ("P0",))]
    memory = start(toy_env, toy_graphs, eps)
    expert = Expert([toy_graphs["s2"]] * 2, [("P0",), ()])
    observe(toy_env, memory, ["P1", "P1"])
    observe(toy_env, memory, ["P2", "P2"])
    assert memory.no_frontier().tolist() == [True, True]
    assert expert.spl(memory).tolist() == [IGNORE_INDEX, IGNORE_INDEX]
