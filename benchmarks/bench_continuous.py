"""Continuous environment speed (R2R-CE and ObjectNav-CE on the procedural world).

Measured on the generated tiny world (CPU, one process):
- ``low_level``: ``HouseSpace.step`` actions per second for a random walk (60 % forward, sliding included);
- ``waypoints``: predictor calls per second (120 x 12 heat map + NMS) at every viewpoint of a house, for the
  ray-cast predictor and the learned one (an untrained network of the default size: the speed, not the quality;
  one torch thread);
- ``episodes``: whole episodes per second through ``ContinuousNavEnv`` at batch 16, R2R-CE driven by the reference
  follower and ObjectNav-CE by the goal follower (``sim.continuous.oracle``), both also by a uniformly random
  waypoint choice, with the low-level actions spent and their rate inside the env (predictor, controller and
  observations included), the time of scoring them (``evaluate_continuous``, geodesic fields warm) and the metrics;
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
import torch

from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.metrics.continuous import evaluate_continuous
from samenav.sim.continuous import (
    FORWARD,
    TURN_LEFT,
    TURN_RIGHT,
    AgentState,
    ContinuousNavEnv,
    ContinuousWorld,
)
from samenav.sim.continuous.oracle import follow_goal, follow_reference, random_waypoints
from samenav.sim.continuous.waypoint_model import LearnedPredictor, ObservationSize, WaypointNet
from samenav.sim.continuous.waypoints import RayCastPredictor, WaypointConfig
from samenav.sim.features import FeatureStore
from samenav.sim.graph import Connectivity
from samenav.world.source import continuous_world

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "continuous.json"
BATCH = 16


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


def bench_waypoints(world: ContinuousWorld, views: FeatureStore, scan: str) -> dict[str, dict[str, float]]:
    space = world.space(scan)
    cfg = WaypointConfig()
    predictors = {"raycast": RayCastPredictor(cfg),
                  "learned": LearnedPredictor(WaypointNet(ObservationSize.of(cfg, views.feature_dim)), cfg)}
    out = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a 36k-parameter network: more intra-op threads only contend (0.7 s/call on 2 loaded)
    for name, predictor in predictors.items():
        count, start, total = 0, time.perf_counter(), 0
        for v in range(len(space.vp_ids)):
            total += len(predictor.predict(space, int(space.vp_floor[v]), space.vp_xy[v], views[scan, space.vp_ids[v]]))
            count += 1
        elapsed = time.perf_counter() - start
        out[name] = {"calls_per_s": count / elapsed, "waypoints_per_call": total / count}
    torch.set_num_threads(threads)
    return out


def bench_episodes(world: ContinuousWorld, views: FeatureStore, episodes: dict[str, list]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for task, eps in episodes.items():
        follower = follow_reference if task == "r2r_ce" else follow_goal
        for name in ("follower", "random"):
            rng = np.random.default_rng(0)
            env = ContinuousNavEnv(world, views)
            entries, low = [], 0
            start = time.perf_counter()
            for lo in range(0, len(eps), BATCH):
                batch = eps[lo : lo + BATCH]
                entries += follower(env, batch) if name == "follower" else random_waypoints(env, batch, rng)
                low += sum(env.low_level_steps)
            elapsed = time.perf_counter() - start
            t0 = time.perf_counter()
            metrics = evaluate_continuous(eps, entries, world)
            score_s = time.perf_counter() - t0
            out[f"{task}/{name}"] = {
                "episodes": len(eps),
                "episodes_per_s": len(eps) / elapsed,
                "low_level_actions_per_s": low / elapsed,
                "low_level_steps_per_episode": low / len(eps),
                "score_s_per_episode": score_s / len(eps),
                "metrics": {k: round(v, 2) for k, v in metrics.items()},
            }
    return out


def markdown(res: dict[str, Any]) -> str:
    wp = res["waypoints"]
    lines = [
        "# Continuous environment benchmark (`benchmarks/bench_continuous.py`)",
        "",
        f"CPU ({res['cpus']} cores, shared), tiny procedural world, batch {BATCH}.",
        "",
        f"- low-level actions (`HouseSpace.step` alone): {res['low_level']['actions_per_s']:.0f} /s (random walk, "
        f"{100 * res['low_level']['collision_rate']:.0f} % of actions obstructed)",
        f"- waypoint predictor: ray-cast {wp['raycast']['calls_per_s']:.0f} calls/s "
        f"({wp['raycast']['waypoints_per_call']:.2f} waypoints per call), learned {wp['learned']['calls_per_s']:.0f} "
        "calls/s",
        f"- setup per house: rebuild {res['setup']['rebuild_s']:.2f} s, geodesic grid {res['setup']['grid_s']:.2f} s",
        "",
        "| task / driver | episodes | episodes/s | low-level actions/s (in the env) | low-level steps/episode | "
        "scoring s/episode | SR | SPL | NE |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in res["episodes"].items():
        m = r["metrics"]
        lines.append(f"| {name} | {r['episodes']} | {r['episodes_per_s']:.2f} | {r['low_level_actions_per_s']:.0f} | "
                     f"{r['low_level_steps_per_episode']:.0f} | {r['score_s_per_episode']:.3f} | {m['sr']:.1f} | "
                     f"{m['spl']:.1f} | {m['ne']:.2f} |")  # fmt: skip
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
        # ObjectNav ids repeat across the splits of one house (train / val_seen): its splits have their own houses
        splits = {"r2r_ce": ("train", "val_seen", "val_unseen"), "objnav_ce": ("train", "val_unseen", "test")}
        episodes = {task: [e for s in names for e in read_episodes(task, s, layout, graphs=graphs)][: args.episodes]
                    for task, names in splits.items()}  # fmt: skip
        world = continuous_world(root, graphs)
        scan = episodes["r2r_ce"][0].scan
        t0 = time.perf_counter()
        world.space(scan)
        t1 = time.perf_counter()
        world.grid(scan)
        t2 = time.perf_counter()
        for ep in (e for eps in episodes.values() for e in eps):  # houses and grids once per scan, outside the timing
            world.grid(ep.scan)
        views = FeatureStore(layout.path("view_features"))
        res = {
            "cpus": os.cpu_count(),
            "setup": {"rebuild_s": t1 - t0, "grid_s": t2 - t1},
            "low_level": bench_low_level(world, scan),
            "waypoints": bench_waypoints(world, views, scan),
            "episodes": bench_episodes(world, views, episodes),
        }
        views.close()
    write_atomic(RESULTS, json.dumps(res, indent=2) + "\n")
    write_atomic(RESULTS.with_suffix(".md"), markdown(res))
    print(markdown(res))
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
