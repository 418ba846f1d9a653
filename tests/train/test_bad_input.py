"""Bad input: one clear message naming what is wrong, a non-zero exit code, and nothing already written lost."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from samenav.errors import (
    CheckpointMismatchError,
    CheckpointNotFoundError,
    ConfigError,
    DataNotFoundError,
    SamenavRunError,
)
from samenav.eval import evaluate
from samenav.train.run import train


def test_missing_data_folder(train_cfg, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(DataNotFoundError, match="nowhere does not exist"):
        train(train_cfg(out, f"data.root={tmp_path / 'nowhere'}"))
    assert not out.exists()  # nothing was written for a run that could not start


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("+data.train_tasks.r2r_typo=1", "unknown task 'r2r_typo'; valid tasks: r2r, rxr_en"),
        ("data.val_tasks=[objectnav]", "unknown task 'objectnav'"),
        ("data.val_tasks=[scalevln]", "scalevln' has no validation splits"),
        ("data.batching=shuffled", "data.batching must be 'sequential' or 'mix'"),
        ("model.img_feat_dim=768", "model.img_feat_dim=768 but the view features"),
    ],
)
def test_bad_config_values(train_cfg, tmp_path, override, message):
    with pytest.raises(ConfigError, match=message) as err:
        train(train_cfg(tmp_path / "run", override))
    assert err.value.exit_code == 2
    assert not (tmp_path / "run" / "metrics.json").exists()


def test_checkpoint_from_another_model_configuration(train_cfg, finished_run):
    before = (finished_run / "metrics.json").read_bytes()
    ckpt_before = (finished_run / "checkpoints" / "last.ckpt").read_bytes()
    with pytest.raises(CheckpointMismatchError, match=r"different model configuration(.|\n)*hidden_size"):
        train(train_cfg(finished_run, "model.hidden_size=32", "ckpt_path=last"))
    assert (finished_run / "metrics.json").read_bytes() == before
    assert (finished_run / "checkpoints" / "last.ckpt").read_bytes() == ckpt_before


def test_eval_of_a_checkpoint_with_a_mismatching_config(eval_cfg, finished_run, tmp_path):
    ckpt = finished_run / "checkpoints" / "last.ckpt"
    with pytest.raises(CheckpointMismatchError, match="shape differs"):
        evaluate(eval_cfg(tmp_path / "ev", f"ckpt={ckpt}", "use_ckpt_config=false", "model.hidden_size=32"))


@pytest.mark.parametrize("override", ["ckpt_path=/nowhere/last.ckpt"])
def test_missing_checkpoint_file(train_cfg, tmp_path, override):
    with pytest.raises(CheckpointNotFoundError, match=r"/nowhere/last\.ckpt does not exist"):
        train(train_cfg(tmp_path / "run", override))


def test_a_file_that_is_not_a_checkpoint(eval_cfg, tmp_path):
    junk = tmp_path / "junk.ckpt"
    junk.write_text("not a checkpoint")
    with pytest.raises(CheckpointMismatchError, match="not a readable checkpoint"):
        evaluate(eval_cfg(tmp_path / "ev", f"ckpt={junk}"))


def test_eval_needs_a_checkpoint_or_the_random_policy(eval_cfg, tmp_path):
    with pytest.raises(ConfigError, match="needs ckpt=PATH"):
        evaluate(eval_cfg(tmp_path / "ev"))
    with pytest.raises(SamenavRunError, match="policy must be one of checkpoint, random"):
        evaluate(eval_cfg(tmp_path / "ev", "policy=oracle"))


@pytest.mark.parametrize(("override", "message"), [
    ("moe.top_k=9", r"model/moe/algo config: need 1 <= top_k <= num_experts, got top_k=9, num_experts=8"),
    ("moe.num_experts=0", r"need 1 <= top_k <= num_experts, got top_k=2, num_experts=0"),
])  # fmt: skip
def test_impossible_moe_sizes_are_one_line_config_errors(train_cfg, tmp_path, override, message):
    with pytest.raises(ConfigError, match=message) as err:
        train(train_cfg(tmp_path / "run", override))
    assert err.value.exit_code == 2 and "\n" not in str(err.value)
    assert not (tmp_path / "run").exists()


def test_a_view_feature_missing_for_a_reachable_viewpoint_fails_before_training(train_cfg, tiny_world, tmp_path):
    """The missing key is the start of a validation episode: before, the run failed at its first validation."""
    import shutil

    import h5py

    from samenav.train.run import build_datamodule

    world = Path(shutil.copytree(tiny_world, tmp_path / "world"))
    dm = build_datamodule(train_cfg(tmp_path / "probe", f"data.root={world}"))
    dm.setup("fit")
    ep = dm.val_sets[0][2][0]
    with h5py.File(dm.layout.path("view_features"), "a") as f:
        del f[f"{ep.scan}_{ep.start_vp}"]
    out = tmp_path / "run"
    with pytest.raises(DataNotFoundError, match=rf"no entry for 1 viewpoint\(s\) that episodes can reach: "
                                                rf"{ep.scan}_{ep.start_vp}"):  # fmt: skip
        train(train_cfg(out, f"data.root={world}"))
    assert not out.exists()


@pytest.mark.parametrize(("args", "message"), [
    (["world.houses.train=0"], "error: world option: houses.train must be at least 1"),
    (["world.camera.feature_dim=abc"], "error: world.camera.feature_dim: Value 'abc' of type 'str' could not be"),
    (["preset=huge"], "error: unknown world preset 'huge'"),
])  # fmt: skip
def test_world_cli_bad_options_are_one_line_and_exit_2(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "samenav.world", "preset=tiny", f"out={tmp_path / 'w'}", *args],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_world_cli_unwritable_output_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    proc = subprocess.run([sys.executable, "-m", "samenav.world", "preset=tiny", f"out={tmp_path / 'file' / 'w'}"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"error: out={tmp_path / 'file' / 'w'}: cannot write the world there" in proc.stderr


@pytest.mark.parametrize(("args", "message"), [
    (["seeds=[]"], "error: reproduce: seeds is empty"),
    (["tables=[nope]"], "error: reproduce: unknown table(s) ['nope']"),
    (["colour=red"], "error: reproduce: unknown option(s)"),
])  # fmt: skip
def test_tables_entry_point_bad_options_exit_2(tmp_path, capsys, monkeypatch, args, message):
    from samenav.tables.reproduce import main

    monkeypatch.chdir(tmp_path)
    assert main([*args, f"runs_dir={tmp_path / 'runs'}", f"results_dir={tmp_path / 'out'}"]) == 2
    assert message in capsys.readouterr().err


# -- scoring: malformed trajectory entries are named; one DTW per episode -------------------------------------
def _two_node_graph():
    import numpy as np

    from samenav.sim.graph import NavGraph

    return NavGraph("s", ["a", "b"], np.zeros((2, 3)), np.array([[0, 1], [1, 0]], dtype=bool))


@pytest.mark.parametrize(("entry", "message"), [
    (["a", "north", 0.0], r"step 0: expected \[viewpoint, heading, elevation\] with numbers"),
    (["a", 0.0], r"step 0: expected \[viewpoint, heading, elevation\] with numbers"),
    (["a", True, 0.0], r"with numbers for heading and elevation"),
    (["a", float("nan"), 0.0], r"step 0: heading and elevation must be finite numbers"),
])  # fmt: skip
def test_a_trajectory_entry_that_is_not_viewpoint_heading_elevation_is_named(entry, message):
    from samenav.sim.env import TrajectoryError, validate_trajectory

    graph = _two_node_graph()
    assert validate_trajectory(graph, [["a", 0.0, 0.0], ["b", 1.5, -0.5]]) == ["a", "b"]
    with pytest.raises(TrajectoryError, match=message):
        validate_trajectory(graph, [entry, ["b", 0.0, 0.0]])


@pytest.mark.parametrize("task", ["r2r", "reverie"])
def test_ndtw_and_sdtw_cost_one_dtw_per_episode(task, monkeypatch):
    import samenav.metrics.navigation as nav
    from samenav.data.episode import Episode
    from samenav.metrics.evaluate import score_episode

    calls = []
    real = nav.dtw
    monkeypatch.setattr(nav, "dtw", lambda *a: calls.append(a) or real(*a))
    ep = Episode(task=task, instr_id="p_0", scan="s", start_vp="a", heading=0.0, instruction="go",
                 instr_encoding=(1,), path=("a", "b"), goal_vps=("b",), obj_id="1" if task == "reverie" else None)
    scores = score_episode(task, ep, ["a", "b"], _two_node_graph())
    assert len(calls) == 1 and scores["sdtw"] == scores["ndtw"] * scores["sr"]


def test_eval_into_an_unwritable_folder_fails_before_evaluating(eval_cfg, tmp_path):
    from samenav.errors import RunFolderError

    (tmp_path / "file").write_text("not a folder")
    with pytest.raises(RunFolderError, match=r"cannot write into .*file/ev"):
        evaluate(eval_cfg(tmp_path / "file" / "ev", "policy=random"))
