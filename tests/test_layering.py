"""Imports run one way: the import-linter layers contract of pyproject.toml holds for the package, and the check
really catches an upward import (a control on a copy of the package with one added)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import samenav

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = Path(samenav.__file__).resolve().parent


def _lint(package_parent: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` with pyproject.toml's contract, importing ``samenav`` from ``package_parent``."""
    pytest.importorskip("importlinter", reason="import-linter (the dev extra) runs the layering contract")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(package_parent), os.environ.get("PYTHONPATH", "")])}
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    return subprocess.run([sys.executable, "-c", code, "--no-cache", str(ROOT / "pyproject.toml")], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=300)  # fmt: skip


def test_the_package_keeps_its_layers():
    proc = _lint(PACKAGE.parent, ROOT)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "one-way layers KEPT" in proc.stdout


def test_an_upward_import_is_caught(tmp_path):
    """The same check on a copy whose simulator imports the tables (function-local, as the known cycles were)."""
    copy = tmp_path / "src" / "samenav"
    shutil.copytree(PACKAGE, copy, symlinks=True, ignore=shutil.ignore_patterns("__pycache__", "conf"))
    graph = copy / "sim" / "graph.py"
    graph.write_text(graph.read_text() + "\n\ndef _upward() -> None:\n    from samenav.tables import render  # noqa\n")
    proc = _lint(copy.parent, tmp_path)
    assert proc.returncode != 0
    assert "samenav.sim is not allowed to import samenav.tables" in proc.stdout
    assert "samenav.sim.graph -> samenav.tables.render" in proc.stdout


def test_the_contract_allows_no_upward_import():
    """No ``ignore_imports``: a helper in the wrong layer is moved down (or handed in from above), never listed."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert config and all(not c.get("ignore_imports") for c in config), [c.get("ignore_imports") for c in config]


def test_the_architecture_page_draws_the_contracts_layers():
    """docs/architecture.md's diagram lists the contract's layers, lowest first, so the page cannot drift."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    layers = next(c for c in config if c["id"] == "layers")["layers"]
    page = (ROOT / "docs" / "architecture.md").read_text()
    section = page[page.index("## Layers"):]
    diagram = section[section.index("```"):section.index("```", section.index("```") + 3)]
    drawn = [line.split("#")[0].strip().lstrip("-> ").strip() for line in diagram.splitlines()[1:] if line.strip()]
    assert drawn == list(reversed(layers))
