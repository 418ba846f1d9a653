"""``{scan}_connectivity.json`` (MatterSim) and ``scans.txt``."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from samenav.world.house import House


def connectivity_entries(house: House) -> list[dict[str, Any]]:
    """One entry per viewpoint; ``unobstructed`` is the navigable adjacency, ``visible`` the line of sight."""
    out = []
    for v, vp in enumerate(house.vp_ids):
        out.append({
            "image_id": vp, "pose": [round(float(x), 6) for x in house.pose(v)],
            "height": round(float(house.height[v]), 6), "included": True,
            "visible": [bool(x) and u != v for u, x in enumerate(house.visible[v])],
            "unobstructed": [bool(x) for x in house.adj[v]],
        })  # fmt: skip
    return out


def write_connectivity(folder: Path, house: House) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{house.scan}_connectivity.json"
    path.write_text(json.dumps(connectivity_entries(house)))
    return path


def write_scans(folder: Path, scans: Sequence[str]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scans.txt"
    path.write_text("".join(f"{s}\n" for s in scans))
    return path
