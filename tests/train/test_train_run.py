"""A training run end to end: Hydra config -> fit -> final evaluation -> metrics.json, checkpoints, submissions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Timer

from samenav.train.results import read_metrics
from samenav.train.run import train

TASKS = ("r2r", "rxr_en", "reverie", "cvdn", "soon", "objnav")


def test_smoke_run_writes_metrics_checkpoints_and_submissions(train_cfg, tmp_path):
    out = tmp_path / "run"
    train(train_cfg(out, "trainer.max_steps=2", "trainer.val_check_interval=2", "seed=3"))

    metrics = read_metrics(out / "metrics.json")
    for task in TASKS:
        for metric in ("sr", "spl", "nspl") if task != "cvdn" else ("gp", "nspl"):
            assert isinstance(metrics[f"val_unseen/{task}/{metric}"], float), (task, metric)
    assert "val_unseen/score" in metrics
    run = metrics["run"]
    assert run["status"] == "done" and run["seed"] == 3 and run["profile"] == "smoke"
    assert run["global_step"] == 2 and run["wall_time_s"] > 0 and run["train_it_per_s"] > 0
    assert any(o.startswith("data.root=") for o in run["overrides"])

    assert torch.load(out / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] == 2
    assert (out / "checkpoints" / "best.ckpt").is_file()
    assert (out / "csv" / "metrics.csv").is_file()
    assert (out / "routing_val.json").is_file()  # MoE routing statistics (the default model has MoE)

    preds = json.loads((out / "submissions" / "submit_reverie_val_unseen.json").read_text())
    assert len(preds) == 3 and {"instr_id", "trajectory", "predObjId"} <= set(preds[0])
    assert metrics["val_unseen/reverie/num_episodes"] == 3


def test_fast_dev_run_is_a_lightning_fast_dev_run(train_cfg, tmp_path):
    out = tmp_path / "dev"
    metrics = train(train_cfg(out, "trainer.fast_dev_run=true"))
    assert metrics["run"]["status"] == "done" and metrics["run"]["global_step"] == 1
    assert not (out / "checkpoints").exists()  # Lightning disables checkpointing under fast_dev_run


def test_blind_and_single_task_and_imitation_variants_train(train_cfg, tmp_path):
    metrics = train(train_cfg(tmp_path / "b", "data=single", "data.train_tasks=reverie", "data.blind=true",
                              "algo=imitation", "trainer.max_steps=1", "trainer.val_check_interval=1"))  # fmt: skip
    assert {k.split("/")[1] for k in metrics if k != "run" and k.count("/") == 2} == {"reverie"}
    assert metrics["run"]["status"] == "done"


def test_cli_runs_and_reports_bad_input_with_exit_code(tmp_path):
    """The real command line: an override to a missing data folder is one clear message and exit code 2."""
    proc = subprocess.run(
        [sys.executable, "-m", "samenav.train", "profile=smoke", "logger=csv", f"data.root={tmp_path / 'nope'}",
         f"hydra.run.dir={tmp_path / 'run'}"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "nope does not exist" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "run" / "metrics.json").exists()


def test_profiles_pick_world_model_and_schedule_together(train_cfg, tmp_path):
    from samenav.train.config import compose_config

    sizes = {}
    for profile in ("smoke", "quick", "full"):
        cfg = compose_config("train", [f"profile={profile}"], tmp_path)
        sizes[profile] = (cfg.data.world_preset, cfg.model.hidden_size, cfg.trainer.max_steps, cfg.optim.lr)
        assert Path(cfg.data.world_dir).name == f"world-{cfg.data.world_preset}-seed0"
        assert cfg.data.root is None  # the embedded world, generated on first use
    # the profile's learning rate wins over train.yaml's default (it used to be silently overwritten)
    assert sizes == {"smoke": ("tiny", 64, 4, 1e-4), "quick": ("small", 64, 1800, 2e-3),
                     "full": ("paper", 768, 20000, 1e-5)}  # fmt: skip
    quick = compose_config("train", ["profile=quick"], tmp_path)
    assert (quick.trainer.accelerator, quick.trainer.devices, quick.trainer.strategy) == ("cpu", 2, "ddp_spawn")
    assert quick.model.attn_dropout == 0.0 and quick.model.dropout == 0.1
    # quick's rate holds for 70% of its 1800 steps, then decays to 5% as they end (a step budget: no wall clock)
    assert quick.trainer.max_time is None
    factor = instantiate(quick.lr_schedule)(max_steps=quick.trainer.max_steps, timer=None)
    assert factor(1259) == 1.0 and factor(1800) == pytest.approx(0.05)
    # quick_time: the same run on its 28-minute wall-clock budget, decaying over the last 30% of that time
    timed = compose_config("train", ["profile=quick_time"], tmp_path)
    clock = {"used": 0.69}
    factor = instantiate(timed.lr_schedule)(max_steps=timed.trainer.max_steps,
                                            timer=Timer(duration=timed.trainer.max_time), used=lambda: clock["used"])
    assert factor(500) == 1.0
    clock["used"] = 1.0
    assert factor(500) == pytest.approx(0.05)
    # the command line has the last word over the profile; the paper's mixture is the default
    cfg = compose_config("train", ["profile=quick", "model=small", "trainer.max_steps=7", "optim.lr=3e-4",
                                   "trainer=gpu"], tmp_path)  # fmt: skip
    assert (cfg.model.hidden_size, cfg.trainer.max_steps, cfg.optim.lr) == (384, 7, 3e-4)
    assert (cfg.trainer.accelerator, cfg.trainer.devices) == ("gpu", 1) and "strategy" not in cfg.trainer
    assert dict(cfg.data.train_tasks) == {"scalevln": 10, "r2r": 1, "rxr_en": 1, "cvdn": 1, "reverie": 1, "soon": 1,
                                          "objnav": 2}  # fmt: skip
    assert (cfg.algo.name, cfg.algo.teacher_weight, cfg.algo.sample_weight) == ("dagger", 0.5, 1.0)
    assert cfg.moe.balance_coef == 0.8
    # quick's DAgger weighs teacher forcing 0.5; an algo on the command line and the paper's tables keep their own
    expected = {
        ("algo=sample",): ("sample", 0.0, 1.0),
        ("algo=imitation",): ("imitation", 1.0, 0.0),
        ("+experiment=main",): ("dagger", 0.2, 1.0),
        ("+experiment=schema", "algo=imitation"): ("imitation", 1.0, 0.0),
    }
    for overrides, weights in expected.items():
        algo = compose_config("train", ["profile=quick", *overrides], tmp_path).algo
        assert (algo.name, algo.teacher_weight, algo.sample_weight) == weights, overrides
    assert compose_config("train", ["profile=smoke"], tmp_path).algo.teacher_weight == 0.2
    assert compose_config("eval", ["profile=quick"], tmp_path).algo.teacher_weight == 0.5  # eval composes quick
    ablation = compose_config("train", ["data=r2r_reverie_objnav"], tmp_path).data.train_tasks
    assert {t for t, r in ablation.items() if r > 0} == {"r2r", "reverie", "objnav"}
