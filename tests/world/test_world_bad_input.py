"""Bad input on the world's own files: a record naming a scan or viewpoint missing from connectivity is an error that
names the file, the record and the field; a bad CLI option fails with the valid ones."""

from __future__ import annotations

import gzip
import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.sim.graph import Connectivity
from samenav.world.__main__ import check_overrides


def _edit_json(path: Path, edit: Callable[[Any], None]) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _edit_jsonl(path: Path, edit: Callable[[Any], None]) -> None:
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    edit(lines)
    path.write_text("".join(json.dumps(x) + "\n" for x in lines))


def _edit_gz(path: Path, edit: Callable[[Any], None]) -> None:
    data = json.loads(gzip.decompress(path.read_bytes()))
    edit(data)
    path.write_bytes(gzip.compress(json.dumps(data).encode()))


def _set(key: str, value: Any) -> Callable[[Any], None]:
    def edit(data: Any) -> None:
        data[0][key] = value

    return edit


def _set_vp(key: str, index: int) -> Callable[[Any], None]:
    def edit(data: Any) -> None:
        data[0][key][index] = "0" * 32

    return edit


def _objnav(edit: Callable[[dict], None]) -> Callable[[Any], None]:
    return lambda data: edit(data[1])


def _ce(edit: Callable[[dict], None]) -> Callable[[Any], None]:
    return lambda data: edit(data["episodes"][0])


MISSING_VP = "viewpoint '" + "0" * 32 + "' is not in the connectivity"
CASES = [
    ("r2r", _edit_json, _set("scan", "nowhere"),
     r"record 0 \(id \d+\), field 'scan': scan 'nowhere' has no connectivity"),
    ("r2r", _edit_json, _set_vp("path", 2), rf"record 0 \(id \d+\), field 'path': {MISSING_VP}"),
    ("reverie", _edit_json, _set_vp("path", -1), rf"record 0 \(id \d+_\d+\), field 'path': {MISSING_VP}"),
    ("soon", _edit_jsonl, _set("scan", "nowhere"), r"record at line 1 \(id \d+\), field 'scan': scan 'nowhere'"),
    ("rxr_en", _edit_jsonl, _set_vp("path", 3), rf"record at line 1 \(id \d+\), field 'path': {MISSING_VP}"),
    ("scalevln", _edit_jsonl, _set_vp("path", 1), rf"record at line 1 \(id \d+_0\), field 'path': {MISSING_VP}"),
    ("cvdn", _edit_json, _set_vp("end_panos", 0), rf"record 0 \(id \d+\), field 'end_panos': {MISSING_VP}"),
    ("r2r_ce", _edit_gz, _ce(lambda e: e.update(scene_id="mp3d/nowhere/nowhere.glb")),
     r"record episodes\[0\] \(id \d+\), field 'scene_id': scan 'nowhere' has no connectivity"),
]  # fmt: skip


@pytest.mark.parametrize(("task", "editor", "edit", "message"), CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_missing_scan_or_viewpoint_is_an_error(tiny_world: Path, tmp_path: Path, task: str, editor: Callable,
                                               edit: Callable, message: str) -> None:  # fmt: skip
    layout = DataLayout(tiny_world)
    src = layout.annotations(task, "train")
    bad = tmp_path / src.name
    shutil.copy(src, bad)
    editor(bad, edit)
    graphs = Connectivity.load(layout.connectivity)
    with pytest.raises(ValueError, match=message) as err:
        read_episodes(task, "train", layout, annotations=bad, graphs=graphs)
    assert str(bad) in str(err.value)


def test_objnav_demo_through_a_missing_viewpoint(tiny_world: Path, tmp_path: Path) -> None:
    layout = DataLayout(tiny_world)
    folder = tmp_path / "objnav"
    shutil.copytree(layout.annotations("objnav", "train"), folder)
    scene = sorted(folder.iterdir())[0]
    _edit_json(scene, _objnav(lambda e: e["path"].__setitem__(1, "0" * 32)))
    graphs = Connectivity.load(layout.connectivity)
    with pytest.raises(ValueError, match=rf"{scene.name}: record 1 \(id \d+\), field 'path': {MISSING_VP}"):
        read_episodes("objnav", "train", layout, annotations=folder, graphs=graphs)


def test_cli_rejects_unknown_options_with_the_valid_ones() -> None:
    assert check_overrides(["preset=tiny", "out=x", "seed=3", "world.houses.train=2"])[-1] == "++world.houses.train=2"
    with pytest.raises(ValueError, match=r"unknown world preset 'huge'; valid presets: paper, small, tiny"):
        check_overrides(["preset=huge"])
    with pytest.raises(ValueError, match=r"unknown option 'sed'; valid options: preset, out, seed"):
        check_overrides(["sed=1"])
    with pytest.raises(ValueError, match=r"unknown world option 'camera.dim'.*camera.feature_dim"):
        check_overrides(["world.camera.dim=5"])


@pytest.mark.slow
def test_cli_writes_a_world(tmp_path: Path) -> None:
    out = tmp_path / "w"
    cmd = [sys.executable, "-m", "samenav.world", "preset=tiny", f"out={out}", "seed=3", "world.houses.train=1",
           "world.episodes.scalevln.train=4"]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    manifest = json.loads((out / "world.json").read_text())
    assert manifest["seed"] == 3 and len(manifest["houses"]["train"]) == 1
    assert manifest["episodes"]["scalevln"]["train"] == 4
    assert not list(tmp_path.glob("*.log")), "the CLI must not litter the working directory"
    bad = subprocess.run([sys.executable, "-m", "samenav.world", "preset=huge", f"out={out}"], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and "valid presets: paper, small, tiny" in bad.stderr
