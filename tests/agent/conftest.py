"""A hand-made two-scan world for the graph-memory and expert tests (real NavGraph + NavBatchEnv).

Scan ``s1`` (z = 0, metres; heading 0 faces +y)::

        D (0, 4)
        |   \\
        B (0, 2) - C (2, 2.5)
        |
    E - A (0, 0)        E = (-2, 0)

Edges A-B, A-E, B-C, B-D, C-D. Scan ``s2`` is a line P0 - P1 - P2 along +y with a step up to P2.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from samenav.data.episode import Episode
from samenav.sim.env import NavBatchEnv
from samenav.sim.graph import Connectivity, NavGraph

DIM = 8


def _graph(scan: str, nodes: dict[str, tuple[float, float, float]], edges: list[tuple[str, str]]) -> NavGraph:
    vps = list(nodes)
    adj = np.zeros((len(vps), len(vps)), dtype=bool)
    for a, b in edges:
        adj[vps.index(a), vps.index(b)] = adj[vps.index(b), vps.index(a)] = True
    return NavGraph(scan, vps, np.array([nodes[v] for v in vps], dtype=float), adj)


@pytest.fixture(scope="session")
def toy_graphs() -> Connectivity:
    s1 = _graph(
        "s1",
        {"A": (0, 0, 0), "B": (0, 2, 0), "C": (2, 2.5, 0), "D": (0, 4, 0), "E": (-2, 0, 0)},
        [("A", "B"), ("A", "E"), ("B", "C"), ("B", "D"), ("C", "D")],
    )
    s2 = _graph("s2", {"P0": (0, 0, 0), "P1": (0, 3, 0), "P2": (0, 6, 1)}, [("P0", "P1"), ("P1", "P2")])
    return Connectivity.from_graphs([s1, s2])


@pytest.fixture(scope="session")
def toy_views(toy_graphs: Connectivity) -> dict[tuple[str, str], np.ndarray]:
    rng = np.random.default_rng(0)
    keys = [(s, vp) for s in toy_graphs for vp in toy_graphs[s].viewpoints]
    return {key: rng.standard_normal((36, DIM)).astype(np.float32) for key in keys}


@pytest.fixture
def toy_env(toy_graphs: Connectivity, toy_views: dict) -> NavBatchEnv:
    return NavBatchEnv(toy_graphs, toy_views)


def make_episode(scan: str, path: tuple[str, ...], task: str = "r2r", goal_vps: tuple[str, ...] = ()) -> Episode:
    return Episode(
        task=task, instr_id=f"{scan}_{'_'.join(path)}", scan=scan, start_vp=path[0], heading=0.0,
        instruction="go", instr_encoding=(101, 2175, 102), path=path, goal_vps=goal_vps or (path[-1],),
    )  # fmt: skip


@pytest.fixture(scope="session")
def toy_episode() -> Callable[..., Episode]:
    """Factory: ``toy_episode(scan, path, task="r2r", goal_vps=())`` (start = path[0], heading 0)."""
    return make_episode
