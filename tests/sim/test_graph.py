"""NavGraph / Connectivity: the connectivity format of docs/formats.md, shortest paths, bad files."""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest

from samenav.sim.graph import Connectivity, ConnectivityError, NavGraph, all_pairs_shortest_paths


def test_nodes_edges_and_positions(conn_dir):
    g = Connectivity.load(conn_dir)["house"]
    assert g.viewpoints == ["A", "B", "C", "D", "E", "F", "G"]  # X is not included: not a node
    np.testing.assert_array_equal(g.positions[g.index["C"]], [4, 3, 0])  # pose[3], pose[7], pose[11]
    assert sorted(g.viewpoints[i] for i in g.neighbors("B")) == ["A", "C", "F"]
    assert g.is_edge("A", "B") and g.is_edge("B", "A") and not g.is_edge("A", "C")
    assert g.edge_length("B", "C") == 4.0
    with pytest.raises(KeyError, match="no edge"):
        g.edge_length("A", "C")


def test_edge_rule_needs_both_ends_included(tmp_path, records, writer):
    # i included and unobstructed[j], but j excluded -> no edge, and j is no node
    recs = records({"P": (0, 0, 0), "Q": (0, 2, 0), "R": (0, 4, 0)}, [("P", "Q"), ("Q", "R")], excluded=("Q",))
    g = NavGraph.from_json(writer(tmp_path, "s", recs))
    assert g.viewpoints == ["P", "R"] and not g.adjacency.any()


def test_shortest_distances_and_paths(conn_dir):
    g = Connectivity.load(conn_dir)["house"]
    assert g.distance("A", "E") == 14.0 and g.distance("F", "E") == 15.0 and g.distance("E", "F") == 15.0
    assert g.shortest_path("A", "E") == ["A", "B", "C", "D", "E"]
    assert g.shortest_path("F", "D") == ["F", "B", "C", "D"]
    assert g.shortest_path("C", "C") == ["C"]
    assert math.isinf(g.distance("A", "G"))
    with pytest.raises(ValueError, match="unreachable"):
        g.shortest_path("A", "G")
    with pytest.raises(KeyError, match="not in scan house"):
        g.distance("A", "X")


def test_distances_match_networkx_dijkstra_bit_for_bit():
    # the reference evaluations use networkx: our Floyd–Warshall + re-summation must agree exactly
    rng = np.random.default_rng(0)
    n = 60
    pos = rng.uniform(0, 20, size=(n, 3))
    adj = np.zeros((n, n), bool)
    for i in range(n):
        for j in np.argsort(np.linalg.norm(pos - pos[i], axis=1))[1:4]:
            adj[i, j] = adj[j, i] = True
    g = NavGraph("rand", [str(i) for i in range(n)], pos, adj)
    ref = nx.Graph()
    for i, j in zip(*np.nonzero(adj)):
        p, q = pos[i].tolist(), pos[j].tolist()
        ref.add_edge(str(i), str(j), weight=((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2) ** 0.5)
    for src, lengths in nx.all_pairs_dijkstra_path_length(ref):
        for dst, d in lengths.items():
            assert g.distance(src, dst) == d


def test_all_pairs_on_a_weight_matrix():
    inf = np.inf
    w = np.array([[0, 1, inf], [1, 0, 2], [inf, 2, 0]])
    dist, nxt = all_pairs_shortest_paths(w)
    np.testing.assert_array_equal(dist, [[0, 1, 3], [1, 0, 2], [3, 2, 0]])
    assert nxt[0, 2] == 1 and nxt[2, 0] == 1


def test_connectivity_is_lazy_and_bounded_by_scans_txt(conn_dir):
    conn = Connectivity.load(conn_dir)
    assert list(conn) == ["house", "stairs"] and "house" in conn and "nope" not in conn
    assert not conn._graphs
    conn["stairs"]
    assert list(conn._graphs) == ["stairs"]
    with pytest.raises(KeyError, match="nope"):
        conn["nope"]
    assert len(Connectivity.load(conn_dir, scans=["house"], lazy=False)._graphs) == 1


def test_missing_files(tmp_path, conn_dir):
    with pytest.raises(ConnectivityError, match=r"scans\.txt"):
        Connectivity.load(tmp_path)
    with pytest.raises(ConnectivityError, match=r"ghost_connectivity\.json"):
        Connectivity.load(conn_dir, scans=["ghost"])


def test_asymmetric_edges_are_an_error_naming_file_and_viewpoints(tmp_path, records, writer, house):
    recs = records(*house)
    recs[2]["unobstructed"][1] = False  # C no longer sees B, B still sees C
    path = writer(tmp_path, "bad", recs)
    with pytest.raises(ConnectivityError, match=r"bad_connectivity.json: asymmetric edge.*\(B\).*C"):
        NavGraph.from_json(path)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("pose", [0.0] * 12, "field 'pose' must be 16 floats.*got 12"),
        ("unobstructed", [True], "field 'unobstructed' must list 8 bools"),
        ("image_id", None, "missing field 'image_id'"),
    ],
)
def test_malformed_entries(tmp_path, records, writer, house, field, value, message):
    recs = records(*house)
    if value is None:
        del recs[3][field]
    else:
        recs[3][field] = value
    with pytest.raises(ConnectivityError, match=rf"bad_connectivity.json: entry 3.*{message}"):
        NavGraph.from_json(writer(tmp_path, "bad", recs))


def test_not_json(tmp_path):
    (tmp_path / "bad_connectivity.json").write_text("{")
    with pytest.raises(ConnectivityError, match="not valid JSON"):
        NavGraph.from_json(tmp_path / "bad_connectivity.json")


def test_records_round_trip(tmp_path, conn_dir, writer):
    g = Connectivity.load(conn_dir)["house"]
    h = NavGraph.from_json(writer(tmp_path, "copy", json.loads(json.dumps(g.to_records()))))
    assert h.viewpoints == g.viewpoints
    np.testing.assert_array_equal(h.dist, g.dist)
    np.testing.assert_array_equal(h.heights, g.heights)
