"""Navigation graph and batched environment speed (issue 2).

Measured (best of ``--repeats``, CPU, one process):
- ``apsp_100``: all-pairs shortest distances + next hops of one 100-viewpoint scan (``all_pairs_shortest_paths``),
  beside networkx's all-pairs Dijkstra paths + lengths, what DUET computes per scan;
- ``load_90x120``: ``Connectivity.load(lazy=False)`` of 90 scans of 120 viewpoints from JSON (parse, checks, APSP);
- ``env``: ``NavBatchEnv.step`` for batch 16 and 64, each element moving to a random neighbour ("neighbour") or to
  a random viewpoint of its scan along the shortest path ("far", every hop recorded), with every viewpoint's features in
  the LRU ("cached") and with no cache (every observation reads the HDF5 file). ``steps_per_s`` counts batched ``step``
  calls, ``element_steps_per_s`` = batch x that.

The environment runs on the tiny procedural world when ``samenav.world.generate`` exists, else on synthetic scans
(viewpoints ~2.2 m apart on a jittered grid, edges to neighbours within 3.2 m, 512-d view features).

    python benchmarks/bench_env.py [--repeats N]   -> benchmarks/results/env.json and env.md
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import networkx as nx
import numpy as np

from samenav.data.episode import Episode
from samenav.sim.env import NavBatchEnv
from samenav.sim.features import FeatureStore
from samenav.sim.graph import Connectivity, NavGraph, all_pairs_shortest_paths, connectivity_records

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "env.json"
BATCHES = (16, 64)
STEPS = 50  # batched steps per timed run


def synthetic_scan(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) on a jittered 2.2 m grid and a connected symmetric adjacency (edges <= 3.2 m)."""
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.unravel_index(np.arange(n), (side, side)), -1) * 2.2
    pos = np.concatenate([grid + rng.uniform(-0.3, 0.3, grid.shape), rng.uniform(1.4, 1.6, (n, 1))], -1)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    adj = (d < 3.2) & ~np.eye(n, dtype=bool)
    return pos, adj


def write_scans(directory: Path, rng: np.random.Generator, scans: int, n: int) -> list[str]:
    directory.mkdir(parents=True, exist_ok=True)
    names = [f"scan{s:03d}" for s in range(scans)]
    for scan in names:
        pos, adj = synthetic_scan(rng, n)
        vps = [f"{rng.integers(2**63):032x}" for _ in range(n)]  # MP3D-like 32-hex ids
        (directory / f"{scan}_connectivity.json").write_text(json.dumps(connectivity_records(vps, pos, adj)))
    (directory / "scans.txt").write_text("\n".join(names) + "\n")
    return names


def best_of(repeats: int, fn: Callable[[], Any]) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def bench_apsp(rng: np.random.Generator, repeats: int) -> dict[str, Any]:
    pos, adj = synthetic_scan(rng, 100)
    graph = NavGraph("bench", [str(i) for i in range(100)], pos, adj)
    ref = nx.Graph()
    for i, j in zip(*np.nonzero(np.triu(adj))):
        ref.add_edge(i, j, weight=float(graph.weights[i, j]))

    def networkx_apsp() -> None:
        dict(nx.all_pairs_dijkstra_path(ref))
        dict(nx.all_pairs_dijkstra_path_length(ref))

    return {
        "viewpoints": 100,
        "edges": int(adj.sum()) // 2,
        "samenav_s": round(best_of(repeats, lambda: all_pairs_shortest_paths(graph.weights)), 5),
        "networkx_dijkstra_s": round(best_of(repeats, networkx_apsp), 5),
    }


def bench_load(tmp: Path, rng: np.random.Generator, repeats: int) -> dict[str, Any]:
    directory = tmp / "connectivity_90x120"
    write_scans(directory, rng, 90, 120)
    size = sum(p.stat().st_size for p in directory.iterdir())
    seconds = best_of(repeats, lambda: Connectivity.load(directory, lazy=False))
    return {"scans": 90, "viewpoints_per_scan": 120, "json_mb": round(size / 2**20, 1), "seconds": round(seconds, 3)}


def synthetic_world(tmp: Path, rng: np.random.Generator) -> tuple[Connectivity, Path]:
    directory = tmp / "world" / "connectivity"
    write_scans(directory, rng, 4, 100)
    graphs = Connectivity.load(directory, lazy=False)
    views = tmp / "world" / "views.hdf5"
    with h5py.File(views, "w") as f:
        for scan in graphs:
            for vp in graphs[scan].viewpoints:
                f.create_dataset(f"{scan}_{vp}", data=rng.standard_normal((36, 512)).astype(np.float32))
    return graphs, views


def tiny_world(tmp: Path) -> tuple[Connectivity, Path] | None:
    try:
        from samenav.world import generate  # type: ignore[attr-defined]
    except ImportError:
        return None
    from samenav.data.layout import DataLayout

    layout = DataLayout(generate("tiny", tmp / "tiny", seed=0))
    return Connectivity.load(layout.connectivity, lazy=False), layout.path("view_features")


def run_env(env: NavBatchEnv, episodes: list[Episode], far: bool, rng: np.random.Generator) -> float:
    """Seconds for ``STEPS`` batched steps after a reset (targets drawn beforehand, outside the timing)."""
    env.reset(episodes)
    nodes = [env.graphs[ep.scan].index[ep.start_vp] for ep in episodes]
    plans = []
    for _ in range(STEPS):
        targets = []
        for b, ep in enumerate(episodes):
            graph = env.graphs[ep.scan]
            if far:
                reachable = np.flatnonzero(np.isfinite(graph.dist[nodes[b]]))
                nodes[b] = int(rng.choice(reachable))
            else:
                nbrs = graph.neighbors(nodes[b])
                nodes[b] = int(rng.choice(nbrs)) if len(nbrs) else nodes[b]
            targets.append(graph.viewpoints[nodes[b]])
        plans.append(targets)
    start = time.perf_counter()
    for targets in plans:
        env.step(targets)
    return time.perf_counter() - start


def bench_env(graphs: Connectivity, views: Path, rng: np.random.Generator, repeats: int) -> dict[str, Any]:
    starts = [(scan, vp) for scan in graphs for vp in graphs[scan].viewpoints]
    movable = [k for k, (scan, vp) in enumerate(starts) if len(graphs[scan].neighbors(vp))]
    out: dict[str, Any] = {}
    for cache in ("cached", "uncached"):
        store = FeatureStore(views, cache_size=len(starts) + 64 if cache == "cached" else 0)
        if cache == "cached":  # a warm LRU: every viewpoint's features already read once
            for scan, vp in starts:
                store[scan, vp]
        env = NavBatchEnv(graphs, store)
        for batch in BATCHES:
            picks = rng.choice(movable, batch)
            episodes = [Episode(task="r2r", instr_id=str(i), scan=starts[k][0], start_vp=starts[k][1], heading=0.0,
                                instruction="", instr_encoding=(101, 102)) for i, k in enumerate(picks)]  # fmt: skip
            for mode in ("neighbour", "far"):
                far = mode == "far"
                run_env(env, episodes, far, rng)  # warm-up: candidate tables, feature cache
                seconds = min(run_env(env, episodes, far, rng) for _ in range(repeats))
                hops = np.mean([len(t) - 1 for t in env.trajectories]) / STEPS
                out[f"{cache}/b{batch}/{mode}"] = {
                    "steps_per_s": round(STEPS / seconds, 1),
                    "element_steps_per_s": round(STEPS * batch / seconds, 0),
                    "hops_per_step": round(float(hops), 2),
                }
        store.close()
    return out


def markdown(results: dict[str, Any]) -> str:
    apsp, load = results["apsp_100"], results["load_90x120"]
    lines = [
        "# Environment benchmark (`benchmarks/bench_env.py`)",
        "",
        f"CPU, {results['cpus']} cores; environment on the {results['env_graphs']}.",
        "",
        f"- APSP, one {apsp['viewpoints']}-viewpoint scan ({apsp['edges']} edges): {apsp['samenav_s'] * 1e3:.1f} ms "
        f"(networkx all-pairs Dijkstra paths + lengths, as DUET: {apsp['networkx_dijkstra_s'] * 1e3:.1f} ms)",
        f"- Load {load['scans']} scans x {load['viewpoints_per_scan']} viewpoints ({load['json_mb']} MB JSON, "
        f"parse + checks + APSP): {load['seconds']:.2f} s",
        "",
        "| features | batch | targets | steps/s | element steps/s | hops/step |",
        "|---|---|---|---|---|---|",
    ]
    for key, r in results["env"].items():
        cache, batch, mode = key.split("/")
        lines.append(f"| {cache} | {batch[1:]} | {mode} | {r['steps_per_s']} | {r['element_steps_per_s']:.0f} | "
                     f"{r['hops_per_step']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv or [])
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        world = tiny_world(tmp)
        env_graphs = "tiny procedural world" if world else "synthetic scans (4 x 100 viewpoints, 512-d features)"
        graphs, views = world or synthetic_world(tmp, rng)
        results = {
            "cpus": os.cpu_count(),
            "env_graphs": env_graphs,
            "apsp_100": bench_apsp(rng, args.repeats),
            "load_90x120": bench_load(tmp, rng, args.repeats),
            "env": bench_env(graphs, views, rng, args.repeats),
        }
    write_atomic(RESULTS, json.dumps(results, indent=2) + "\n")
    write_atomic(RESULTS.with_suffix(".md"), markdown(results))
    print(markdown(results))
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
