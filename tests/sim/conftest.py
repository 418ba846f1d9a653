"""Tiny hand-made connectivity files in the real format, written to tmp_path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from samenav.sim.graph import connectivity_records

# house: A -3- B -4- C -3- D -4- E, and B -4- F (F due west of B); G is isolated; X is not included.
HOUSE = {
    "A": (0, 0, 0), "B": (0, 3, 0), "C": (4, 3, 0), "D": (4, 6, 0), "E": (4, 10, 0), "F": (-4, 3, 0),
    "G": (9, 9, 0), "X": (0, -3, 0),
}  # fmt: skip
HOUSE_EDGES = [("A", "B"), ("B", "C"), ("C", "D"), ("D", "E"), ("B", "F"), ("A", "X")]

# stairs: neighbours of S0 in characteristic directions (pointIds worked out in test_env.py)
STAIRS = {"S0": (0, 0, 0), "S1": (0, 0.5, -2), "S2": (2, 0, 0), "S3": (-1, -(3**0.5), 0), "S4": (0, -2, 1.2)}
STAIRS_EDGES = [("S0", "S1"), ("S0", "S2"), ("S0", "S3"), ("S0", "S4")]


def scan_records(positions: dict, edges: list, excluded: tuple[str, ...] = ()) -> list[dict]:
    vps = list(positions)
    adj = np.zeros((len(vps), len(vps)), dtype=bool)
    for a, b in edges:
        adj[vps.index(a), vps.index(b)] = adj[vps.index(b), vps.index(a)] = True
    return connectivity_records(vps, np.array([positions[v] for v in vps], float), adj,
                                included=[v not in excluded for v in vps])  # fmt: skip


def write_scan(directory: Path, scan: str, records: list[dict]) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{scan}_connectivity.json"
    path.write_text(json.dumps(records))
    with open(directory / "scans.txt", "a") as f:
        f.write(scan + "\n")
    return path


@pytest.fixture
def records():
    """records(positions, edges, excluded=()) -> connectivity JSON entries."""
    return scan_records


@pytest.fixture
def writer():
    """writer(directory, scan, records) -> path of the written connectivity file."""
    return write_scan


@pytest.fixture
def house() -> tuple[dict, list]:
    return HOUSE, HOUSE_EDGES


@pytest.fixture
def conn_dir(tmp_path: Path) -> Path:
    directory = tmp_path / "connectivity"
    write_scan(directory, "house", scan_records(HOUSE, HOUSE_EDGES, excluded=("X",)))
    write_scan(directory, "stairs", scan_records(STAIRS, STAIRS_EDGES))
    return directory
