"""Continuous environment speed (R2R-CE on the procedural world).

Measured on the generated tiny world (CPU, one process):
- ``low_level``: ``HouseSpace.step`` actions per second for a random walk (60 % forward, sliding included);
- ``waypoints``: ``predict_waypoints`` calls per second (120 x 12 heat map + NMS) at every viewpoint of a house;
- ``episodes``: whole R2R-CE episodes per second through ``ContinuousNavEnv`` (batch 8) driven by the reference
  follower (``sim.continuous.oracle``) and by a uniformly random waypoint choice, with the low-level actions spent,
  the time of scoring them (``evaluate_continuous``, geodesic fields warm) and the follower's metrics;
- ``setup``: rebuilding one house from ``world.json`` and building its geodesic grid.

    python benchmarks/bench_continuous.py [--episodes N]   -> benchmarks/results/continuous.json and .md
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.sim.continuous import (
    FORWARD,
    TURN_LEFT,
    TURN_RIGHT,
    AgentState,
    ContinuousNavEnv,
    ContinuousWorld,
    add_positions,
    evaluate_continuous,
    predict_waypoints,
)
from samenav.sim.continuous.oracle import follow_reference
from samenav.sim.features import FeatureStore
from samenav.sim.graph import Connectivity

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "continuous.json"
BATCH = 8


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def bench_low_level(world: ContinuousWorld, scan: str, n: int = 5000) -> dict[str, float]:
    space = world.space(scan)
    rng = np.random.default_rng(0)
    actions = rng.choice([FORWARD, FORWARD, FORWARD, TURN_LEFT, TURN_RIGHT], size=n).tolist()
    v = int(np.flatnonzero(space.vp_floor == 0)[0])
    state = AgentState(float(space.vp_xy[v, 0]), float(space.vp_xy[v, 1]), 0, 0.0)
    collisions = 0
    start = time.perf_counter()
    for a in actions:
        state, hit = space.step(state, a)
        collisions += hit
    elapsed = time.perf_counter() - start
    return {"actions_per_s": n / elapsed, "collision_rate": collisions / n}


def bench_waypoints(world: ContinuousWorld, scan: str) -> dict[str, float]:
    space = world.space(scan)
    count, start, total = 0, time.perf_counter(), 0
    for v in range(len(space.vp_ids)):
        total += len(predict_waypoints(space, int(space.vp_floor[v]), space.vp_xy[v]))
        count += 1
    elapsed = time.perf_counter() - start
    return {"calls_per_s": count / elapsed, "waypoints_per_call": total / count}


def random_policy(env: ContinuousNavEnv, episodes: list, rng: np.random.Generator, max_steps: int = 20) -> list[dict]:
    obs = env.reset(episodes)
    done = np.zeros(len(episodes), dtype=bool)
    for _ in range(max_steps):
        targets = []
        for b, o in enumerate(obs):
            choice = int(rng.integers(len(o.candidates) + 1)) if not done[b] else 0
            done[b] |= choice == 0
            targets.append(None if done[b] else o.candidates[choice - 1].viewpoint)
        if done.all():
            break
        obs = env.step(targets)
    entries = [{"instr_id": ep.instr_id, "trajectory": t} for ep, t in zip(episodes, env.trajectories)]
    return add_positions(env, entries)


def bench_episodes(world: ContinuousWorld, views: FeatureStore, episodes: list) -> dict[str, Any]:
    out: dict[str, Any] = {}
    rng = np.random.default_rng(0)
    for name in ("reference_follower", "random"):
        env = ContinuousNavEnv(world, views)
        entries, low = [], 0
        start = time.perf_counter()
        for lo in range(0, len(episodes), BATCH):
            batch = episodes[lo : lo + BATCH]
            entries += follow_reference(env, batch) if name == "reference_follower" else random_policy(env, batch, rng)
            low += sum(env.low_level_steps)
        elapsed = time.perf_counter() - start
        t0 = time.perf_counter()
        metrics = evaluate_continuous(episodes, entries, world)
        score_s = time.perf_counter() - t0
        out[name] = {
            "episodes_per_s": len(episodes) / elapsed,
            "low_level_steps_per_episode": low / len(episodes),
            "score_s_per_episode": score_s / len(episodes),
            "metrics": {k: round(v, 2) for k, v in metrics.items()},
        }
    return out


def markdown(res: dict[str, Any]) -> str:
    lines = [
        "# Continuous environment benchmark (`benchmarks/bench_continuous.py`)",
        "",
        f"CPU ({res['cpus']} cores, shared), tiny procedural world, {res['num_episodes']} R2R-CE episodes, "
        f"batch {BATCH}.",
        "",
        f"- low-level actions: {res['low_level']['actions_per_s']:.0f} /s (random walk, "
        f"{100 * res['low_level']['collision_rate']:.0f} % of actions obstructed)",
        f"- waypoint predictor: {res['waypoints']['calls_per_s']:.0f} calls/s, "
        f"{res['waypoints']['waypoints_per_call']:.2f} waypoints per call",
        f"- setup per house: rebuild {res['setup']['rebuild_s']:.2f} s, geodesic grid {res['setup']['grid_s']:.2f} s",
        "",
        "| driver | episodes/s | low-level steps/episode | scoring s/episode | SR | SPL | nDTW | NE |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in res["episodes"].items():
        m = r["metrics"]
        lines.append(f"| {name} | {r['episodes_per_s']:.2f} | {r['low_level_steps_per_episode']:.0f} | "
                     f"{r['score_s_per_episode']:.3f} | {m['sr']:.1f} | {m['spl']:.1f} | {m['ndtw']:.1f} | "
                     f"{m['ne']:.2f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=48)
    args = parser.parse_args(argv or [])
    from samenav.world import generate

    with tempfile.TemporaryDirectory() as tmp:
        root = generate("tiny", Path(tmp) / "tiny", seed=0)
        layout = DataLayout(root)
        graphs = Connectivity.load(layout.connectivity)
        episodes = [e for s in ("train", "val_seen", "val_unseen") for e in read_episodes("r2r_ce", s, layout,
                                                                                           graphs=graphs)]  # fmt: skip
        episodes = episodes[: args.episodes]
        world = ContinuousWorld(root, graphs)
        scan = episodes[0].scan
        t0 = time.perf_counter()
        world.space(scan)
        t1 = time.perf_counter()
        world.grid(scan)
        t2 = time.perf_counter()
        for ep in episodes:  # houses and grids are built once per scan; keep that out of the episode timing
            world.grid(ep.scan)
        views = FeatureStore(layout.path("view_features"))
        res = {
            "cpus": os.cpu_count(),
            "num_episodes": len(episodes),
            "setup": {"rebuild_s": t1 - t0, "grid_s": t2 - t1},
            "low_level": bench_low_level(world, scan),
            "waypoints": bench_waypoints(world, scan),
            "episodes": bench_episodes(world, views, episodes),
        }
        views.close()
    write_atomic(RESULTS, json.dumps(res, indent=2) + "\n")
    write_atomic(RESULTS.with_suffix(".md"), markdown(res))
    print(markdown(res))
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
