"""Fixtures for the table tests: the real specs, and synthetic run directories the tests write."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pytest

from samenav.tables.collect import run_dir
from samenav.tables.spec import TableSpec, load_specs

ROOT = Path(__file__).resolve().parents[2]
SPECS_DIR = ROOT / "experiments" / "specs"


@pytest.fixture(scope="session")
def specs() -> dict[str, TableSpec]:
    return load_specs(SPECS_DIR)


WriteRun = Callable[..., Path]


@pytest.fixture
def write_run(tmp_path: Path) -> WriteRun:
    """Write ``metrics.json`` (and optionally ``run.json``) for one (table, row, seed) under ``tmp_path/runs``."""

    def write(
        table: str,
        row: str,
        seed: int,
        metrics: Mapping[str, float] | None = None,
        run: Mapping[str, Any] | None = None,
        record: Mapping[str, Any] | None = None,
        profile: str = "smoke",
    ) -> Path:
        path = run_dir(tmp_path / "runs", profile, table, row, seed)
        path.mkdir(parents=True, exist_ok=True)
        if metrics is not None:
            data = {**metrics, "run": {"seed": seed, "wall_time_s": 10.0, "status": "done", **(run or {})}}
            (path / "metrics.json").write_text(json.dumps(data))
        if record is not None:
            (path / "run.json").write_text(json.dumps(record))
        return path

    return write
