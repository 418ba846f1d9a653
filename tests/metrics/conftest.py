"""The hand-worked house every metric test scores on.

    F -4- B -4- C          A(0,0) B(0,3) C(4,3) D(4,6) E(4,10) F(-4,3), z = 0; G(9,9) isolated
          |     |          edges: A-B 3, B-C 4, C-D 3, D-E 4, B-F 4
          3     3          d(A,C) 7, d(A,D) 10, d(A,E) 14, d(A,F) 7, d(B,D) 7, d(C,F) 8, d(D,F) 11, d(E,F) 15
          |     |
          A     D -4- E
"""

from __future__ import annotations

import numpy as np
import pytest

from samenav.sim.graph import Connectivity, NavGraph

POSITIONS = {"A": (0, 0, 0), "B": (0, 3, 0), "C": (4, 3, 0), "D": (4, 6, 0), "E": (4, 10, 0), "F": (-4, 3, 0),
             "G": (9, 9, 0)}  # fmt: skip
EDGES = [("A", "B"), ("B", "C"), ("C", "D"), ("D", "E"), ("B", "F")]


@pytest.fixture(scope="session")
def house() -> NavGraph:
    vps = list(POSITIONS)
    adj = np.zeros((len(vps), len(vps)), bool)
    for a, b in EDGES:
        adj[vps.index(a), vps.index(b)] = adj[vps.index(b), vps.index(a)] = True
    return NavGraph("house", vps, np.array([POSITIONS[v] for v in vps], float), adj)


@pytest.fixture(scope="session")
def graphs(house) -> Connectivity:
    return Connectivity.from_graphs([house])
