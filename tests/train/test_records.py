"""What a run records about itself: code version, config and its hash, seed, budget, machine, per-episode results;
and that a step-budgeted run is a function of (code, config, seed)."""

from __future__ import annotations

import gzip
import json
import subprocess
from pathlib import Path

import pytest

from samenav.train.results import (
    EPISODES_FILE,
    budget_kind,
    check_config_hash,
    check_episodes,
    code_version,
    config_hash,
    episode_means,
    read_episodes,
    version_label,
    write_episodes,
)
from samenav.train.run import train

TASKS = ("r2r", "rxr_en", "reverie", "cvdn", "soon", "objnav")


def test_a_finished_run_records_code_config_seed_budget_machine_and_episodes(finished_run):
    data = json.loads((finished_run / "metrics.json").read_text())
    run = data["run"]
    assert run["seed"] == 0 and run["budget"] == "steps" and run["global_step"] == 1
    assert run["config_hash"] == config_hash(run["config"]) and run["config"]["trainer"]["max_steps"] == 1
    assert run["config"] == json.loads((finished_run / "config.json").read_text())
    machine = run["machine"]
    assert machine["cores"] >= 1 and machine["cpu"] and machine["matmul_fp32_gflops"] > 0 and "gpu" in machine
    code = run["code"]
    assert code == "unknown" or (len(code["commit"]) == 40 and isinstance(code["dirty"], bool))
    assert run["eval_time_s"] > 0 and run["wall_time_s"] >= run["eval_time_s"]
    episodes = read_episodes(finished_run / EPISODES_FILE)
    assert {(e["split"], e["task"]) for e in episodes} >= {("val_unseen", t) for t in TASKS}
    assert sum(e["task"] == "r2r" for e in episodes) == 3  # eval_max_episodes=3
    check_episodes(episodes, data, str(finished_run))  # the means are metrics.json's numbers
    means = episode_means(episodes)
    assert means["val_unseen/r2r/sr"] == pytest.approx(data["val_unseen/r2r/sr"])


def test_a_per_episode_file_that_disagrees_with_metrics_json_is_named(tmp_path):
    rows = [{"split": "val_unseen", "task": "r2r", "instr_id": "a_0", "sr": 100.0},
            {"split": "val_unseen", "task": "r2r", "instr_id": "a_1", "sr": 0.0}]  # fmt: skip
    path = write_episodes(tmp_path / EPISODES_FILE, rows)
    assert read_episodes(path) == rows
    check_episodes(rows, {"val_unseen/r2r/sr": 50.0}, "run")
    with pytest.raises(ValueError, match=r"run: val_unseen/r2r/sr: the per-episode mean is 50 but metrics.json says"):
        check_episodes(rows, {"val_unseen/r2r/sr": 60.0}, "run")
    with pytest.raises(ValueError, match=r"per-episode results have val_unseen/r2r/sr but metrics.json does not"):
        check_episodes(rows, {}, "run")
    # written reproducibly: the same lines give the same bytes (no timestamp in the gzip header)
    again = write_episodes(tmp_path / "again.jsonl.gz", rows)
    assert path.read_bytes() == again.read_bytes()
    (tmp_path / "bad.jsonl.gz").write_bytes(gzip.compress(b'{"split": "val_unseen"}\n'))
    with pytest.raises(ValueError, match=r"bad.jsonl.gz: line 1: expected an object with string fields"):
        read_episodes(tmp_path / "bad.jsonl.gz")


def test_an_edited_config_no_longer_matches_its_hash():
    config = {"seed": 0, "optim": {"lr": 1e-3}}
    run = {"config": config, "config_hash": config_hash(config)}
    check_config_hash(run, "metrics.json")
    assert config_hash({"optim": {"lr": 1e-3}, "seed": 0}) == run["config_hash"]  # key order does not matter
    with pytest.raises(ValueError, match=r"metrics.json: run.config_hash .* is not the hash of run.config"):
        check_config_hash({**run, "config": {**config, "seed": 1}}, "metrics.json")
    with pytest.raises(ValueError, match="must both be present"):
        check_config_hash({"config": config}, "metrics.json")


def test_budget_kind_and_code_version_outside_git(tmp_path):
    assert budget_kind(None) == "steps" and budget_kind("00:00:28:00") == "time"
    assert code_version(tmp_path) == "unknown" and version_label("unknown") == "unknown"
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "a.py").write_text("x = 1\n")
    git = ["git", "-C", str(tmp_path), "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run([*git, "add", "src"], check=True)
    subprocess.run([*git, "commit", "-qm", "a"], check=True)
    clean = code_version.__wrapped__(tmp_path)
    assert clean["dirty"] is False and version_label(clean) == clean["commit"][:12]
    (tmp_path / "src" / "a.py").write_text("x = 2\n")
    dirty = code_version.__wrapped__(tmp_path)
    assert dirty["dirty"] is True and version_label(dirty).startswith(clean["commit"][:12] + "+dirty.")
    (tmp_path / "src" / "a.py").write_text("x = 3\n")
    assert version_label(code_version.__wrapped__(tmp_path)) != version_label(dirty)  # another edit, another version


@pytest.mark.slow
def test_two_runs_of_the_same_config_and_seed_give_identical_metrics(train_cfg, tmp_path):
    """A step budget makes the run a function of (code, config, seed): same metrics, same per-episode results."""
    overrides = ("trainer.max_steps=6", "trainer.val_check_interval=3", "seed=3", "eval_max_episodes=6")
    results = []
    for name in ("a", "b"):
        out = tmp_path / name
        data = train(train_cfg(out, *overrides))
        results.append(({k: v for k, v in data.items() if k != "run"}, data["run"], read_episodes(out / EPISODES_FILE)))
    (m_a, run_a, ep_a), (m_b, run_b, ep_b) = results
    assert m_a == m_b and ep_a == ep_b and len(ep_a) > 0
    assert run_a["global_step"] == run_b["global_step"] == 6
    # the configs differ only in where the run writes
    config_a = json.dumps(run_a["config"], sort_keys=True).replace(str(tmp_path / "a"), "<out>")
    config_b = json.dumps(run_b["config"], sort_keys=True).replace(str(tmp_path / "b"), "<out>")
    assert config_a == config_b


def test_a_time_budget_is_recorded_as_such(train_cfg, tmp_path):
    out = tmp_path / "timed"
    data = train(train_cfg(out, "trainer.max_time=00:01:00:00", "trainer.max_steps=1", "evaluate=false"))
    assert data["run"]["budget"] == "time"
    assert not Path(out / EPISODES_FILE).exists()  # nothing evaluated, nothing per episode
