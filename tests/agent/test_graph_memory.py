"""Graph memory on a hand-made 2-element batch: node order, masks, embeddings, position features, distances."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from samenav.agent.batching import batch_observations, text_inputs
from samenav.agent.graph_memory import GraphMemory, scan_hops
from samenav.models.inputs import PanoramaState

H = 6
STOP = [0, 1, 0, 1, 0, 0, 0]


def fake_pano(b: int, seed: int) -> PanoramaState:
    g = torch.Generator().manual_seed(seed)
    embeds = torch.randn(b, 36, H, generator=g).requires_grad_()
    return PanoramaState(embeds=embeds, mask=torch.ones(b, 36, dtype=torch.bool), num_views=36)


@pytest.fixture
def walk(toy_env, toy_graphs, toy_episode):
    """Element 0 walks A -> B -> D -> B in s1, element 1 walks P0 -> P1 (then stops) in s2."""
    episodes = [toy_episode("s1", ("A", "B", "D")), toy_episode("s2", ("P0", "P1", "P2"))]
    obs = toy_env.reset(episodes)
    memory = GraphMemory([toy_graphs["s1"], toy_graphs["s2"]])
    states = []

    def step(targets, active=None, seed=0):
        """Update with the ``active`` elements' observations only (as a rollout does); the whole batch's inputs."""
        nonlocal obs
        if targets is not None:
            obs = toy_env.step(targets)
        batch = batch_observations(obs)
        pano = fake_pano(2, seed)
        if active is None:
            memory.update(batch, pano)
        else:
            rows = np.flatnonzero(active)
            sub = PanoramaState(embeds=pano.embeds[rows], mask=pano.mask[rows], num_views=pano.num_views)
            memory.update(batch_observations([obs[b] for b in rows]), sub, rows)
        states.append((batch, pano))
        return memory.nav_inputs(batch, pano)

    return memory, step, states


def test_first_step_layout(walk, toy_graphs):
    memory, step, states = walk
    nav = step(None)
    _, pano = states[0]
    assert memory.node_vps == [["A", "B", "E"], ["P0", "P1"]]
    assert nav.gmap_mask.tolist() == [[True] * 4, [True, True, True, False]]
    assert nav.gmap_visited.tolist() == [[False, True, False, False], [False, True, False, False]]
    assert nav.gmap_step_ids.tolist() == [[0, 1, 0, 0], [0, 1, 0, 0]]
    e = pano.embeds.detach()
    torch.testing.assert_close(nav.gmap_embeds[0, 0], torch.zeros(H))
    torch.testing.assert_close(nav.gmap_embeds[0, 1], e[0].mean(0))
    torch.testing.assert_close(nav.gmap_embeds[0, 2], e[0, 12])  # B seen in view 12 (straight ahead)
    torch.testing.assert_close(nav.gmap_embeds[0, 3], e[0, 21])  # E seen in view 21 (left)
    torch.testing.assert_close(nav.gmap_embeds[1, 3], torch.zeros(H))  # padding
    pos = nav.gmap_pos_fts
    torch.testing.assert_close(pos[0, 0], torch.tensor(STOP, dtype=torch.float32))
    torch.testing.assert_close(pos[0, 1], torch.tensor(STOP, dtype=torch.float32))  # the agent's own node
    torch.testing.assert_close(pos[0, 2], torch.tensor([0, 1, 0, 1, 2 / 30, 2 / 30, 0.1]))
    torch.testing.assert_close(pos[0, 3], torch.tensor([-1, 0, 0, 1, 2 / 30, 2 / 30, 0.1]), atol=1e-6, rtol=0)
    torch.testing.assert_close(pos[1, 3], torch.zeros(7))
    s1 = toy_graphs["s1"]
    ix = [s1.index[v] for v in ("A", "B", "E")]
    torch.testing.assert_close(nav.gmap_pair_dists[0, 1:, 1:], torch.tensor(s1.dist[np.ix_(ix, ix)]).float())
    assert nav.gmap_pair_dists[0, 0].abs().sum() == 0 and nav.gmap_pair_dists[1, 3].abs().sum() == 0
    # local branch: [stop] + 36 views; candidates B (view 12) and E (view 21) point at their map nodes
    assert nav.local_embeds.shape == (2, 37, H)
    l2g = nav.local_to_global[0]
    assert l2g[0] == 0 and l2g[13] == 2 and l2g[22] == 3 and (l2g[1:] > 0).sum() == 2
    assert nav.local_nav_mask[0].nonzero().flatten().tolist() == [0, 13, 22]
    torch.testing.assert_close(nav.local_pos_fts[0, :, :7], pos[0, 1].expand(37, 7))  # start node = here
    torch.testing.assert_close(nav.local_pos_fts[0, 13, 7:], pos[0, 2])
    assert nav.local_pos_fts[0, 5, 7:].abs().sum() == 0


def test_walk_revisit_and_running_mean(walk, toy_graphs):
    memory, step, states = walk
    step(None, seed=0)
    nav = step(["B", "P1"], seed=1)
    assert memory.node_vps[0] == ["A", "B", "E", "D", "C"]
    # map distances use observed edges only: C - D is not observed yet (neither is visited)
    assert nav.gmap_pair_dists[0, 4, 5].item() == pytest.approx(2 + np.hypot(2, 0.5))
    s1 = toy_graphs["s1"]
    assert s1.distance("C", "D") == pytest.approx(2.5)
    assert nav.gmap_pos_fts[0, 1, 6].item() == pytest.approx(0.1)  # A is one hop back from B
    assert nav.gmap_pos_fts[0, 3, 6].item() == pytest.approx(0.2)  # E: two hops
    torch.testing.assert_close(nav.gmap_embeds[0, 2], states[1][1].embeds.detach()[0].mean(0))  # B rewritten

    nav = step(["D", None], active=[True, False], seed=2)
    e1, e2 = states[1][1].embeds.detach(), states[2][1].embeds.detach()
    torch.testing.assert_close(nav.gmap_embeds[0, 5], (e1[0, 15] + e2[0, 16]) / 2)  # C seen from B and from D
    order = [s1.index[v] for v in memory.node_vps[0]]
    torch.testing.assert_close(nav.gmap_pair_dists[0, 1:, 1:], torch.tensor(s1.dist[np.ix_(order, order)]).float())
    assert nav.gmap_step_ids[0].tolist() == [0, 1, 2, 0, 3, 0]
    assert nav.gmap_step_ids[1].tolist() == [0, 1, 2, 0, 0, 0]  # inactive element untouched
    assert nav.gmap_visited[0].tolist() == [False, True, True, False, True, False]

    nav = step(["B", None], active=[True, False], seed=3)
    assert nav.gmap_step_ids[0].tolist() == [0, 1, 4, 0, 3, 0]
    torch.testing.assert_close(nav.gmap_embeds[0, 2], states[3][1].embeds.detach()[0].mean(0))
    # gradients reach the panorama of step 1 through E's frontier embedding
    nav.gmap_embeds[0, 3].sum().backward()
    grad = states[0][1].embeds.grad
    assert grad is not None and grad[0, 21].abs().sum() > 0 and grad[0, 20].abs().sum() == 0


def test_scan_distances(toy_env, toy_graphs, toy_episode):
    s1 = toy_graphs["s1"]
    obs = toy_env.reset([toy_episode("s1", ("A", "B"))])
    memory = GraphMemory([s1], distances="scan")
    for target in (None, "B"):
        if target:
            obs = toy_env.step([target])
        batch = batch_observations(obs)
        pano = fake_pano(1, 0)
        memory.update(batch, pano)
        nav = memory.nav_inputs(batch, pano)
    order = [s1.index[v] for v in memory.node_vps[0]]
    torch.testing.assert_close(nav.gmap_pair_dists[0, 1:, 1:], torch.tensor(s1.dist[np.ix_(order, order)]).float())
    hops = scan_hops(s1)
    assert hops[s1.index["A"], s1.index["C"]] == 2 and hops[s1.index["E"], s1.index["D"]] == 3


def test_text_inputs_padding(toy_episode):
    eps = [toy_episode("s1", ("A",)), toy_episode("s2", ("P0",), task="soon")]
    eps[1] = type(eps[1])(**{**eps[1].__dict__, "instr_encoding": (101, 7, 8, 102)})
    txt = text_inputs(eps)
    assert txt.ids.tolist() == [[101, 2175, 102, 0], [101, 7, 8, 102]]
    assert txt.mask.sum(1).tolist() == [3, 4]
    assert txt.task_ids.tolist() == [0, 4]


def test_map_distances_are_shortest_paths_over_the_observed_edges(tiny_world):
    """Random multi-hop walks on the tiny world: the incremental distances equal Floyd-Warshall over the edges the
    agent has observed (every visited node to each of its neighbours), for every element after every step."""
    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.sim.env import NavBatchEnv
    from samenav.sim.graph import Connectivity, all_pairs_shortest_paths

    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    episodes = read_episodes("r2r", "train", layout, graphs=graphs)[::9][:6]
    views = {(e.scan, vp): np.zeros((36, 2), dtype=np.float32) for e in episodes for vp in graphs[e.scan].viewpoints}
    env = NavBatchEnv(graphs, views)
    obs = env.reset(episodes)
    memory = GraphMemory([graphs[e.scan] for e in episodes])
    rng = np.random.default_rng(0)
    for _ in range(8):
        memory.update(batch_observations(obs), fake_pano(len(episodes), 0))
        for b, ep in enumerate(episodes):
            g, n = graphs[ep.scan], int(memory.num_nodes[b])
            idx = memory.scan_index[b, :n]
            visited = memory.visited[b, :n]
            observed = g.adjacency[np.ix_(idx, idx)] & (visited[:, None] | visited[None, :])
            weights = np.where(observed, g.weights[np.ix_(idx, idx)], np.inf)
            expected, _ = all_pairs_shortest_paths(weights)
            np.testing.assert_allclose(memory.dist[b, :n, :n], expected, rtol=1e-9, atol=1e-9)
        frontier = memory.frontier()
        targets = [memory.node_vps[b][rng.choice(np.flatnonzero(f))] if f.any() else None
                   for b, f in enumerate(frontier)]  # fmt: skip
        obs = env.step(targets)
