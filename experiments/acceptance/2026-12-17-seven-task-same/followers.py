"""Bounds for Table 5's cells: the privileged followers and random waypoint choices on the same episodes.

The small world's val_unseen R2R-CE and ObjectNav-CE episodes (all 510 of each), driven through the same
continuous env and ray-cast waypoint predictor as the zero-shot agent: R2R-CE by the reference follower,
ObjectNav-CE by the goal follower (``samenav.sim.continuous.oracle``), each also by uniformly random waypoint
choices (``benchmarks/bench_continuous.py``'s drivers).

    python experiments/acceptance/2026-12-17-seven-task-same/followers.py [WORLD]   -> followers.json beside it
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_continuous import bench_episodes  # noqa: E402

from samenav.data.layout import DataLayout  # noqa: E402
from samenav.data.readers import read_episodes  # noqa: E402
from samenav.sim.features import FeatureStore  # noqa: E402
from samenav.sim.graph import Connectivity  # noqa: E402
from samenav.world.source import continuous_world  # noqa: E402


def main(root: Path) -> dict:
    layout = DataLayout(root)
    graphs = Connectivity.load(layout.connectivity)
    episodes = {t: read_episodes(t, "val_unseen", layout, graphs=graphs) for t in ("r2r_ce", "objnav_ce")}
    views = FeatureStore(layout.path("view_features"))
    try:
        res = bench_episodes(continuous_world(root, graphs), views, episodes)
    finally:
        views.close()
    out = {k: {"episodes": v["episodes"], "metrics": v["metrics"]} for k, v in res.items()}
    (HERE / "followers.json").write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    print(json.dumps(main(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "data" / "world-small-seed0"), indent=1))
