"""Data-parallel training (CPU ddp_spawn, 2 processes) and Hydra multirun from the command line."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from samenav.train.results import read_metrics
from samenav.train.run import train


@pytest.mark.slow
def test_ddp_spawn_on_two_cpu_processes(train_cfg, tmp_path):
    out = tmp_path / "ddp"
    time_decay = ["lr_schedule.name=linear", "lr_schedule.clock=time", "lr_schedule.decay_fraction=1.0",
                  "trainer.max_time=00:00:30:00"]  # rank 0's clock is broadcast: the ranks' rates stay equal
    metrics = train(train_cfg(out, "trainer=ddp", "trainer.strategy=ddp_spawn", "trainer.accelerator=cpu",
                              "trainer.devices=2", "trainer.max_steps=2", "trainer.val_check_interval=2",
                              *time_decay))  # fmt: skip
    run = metrics["run"]
    assert run["status"] == "done" and run["global_step"] == 2
    assert run["batch_size"] == 4  # data.batch_size=2 per rank x 2 ranks
    assert "val_unseen/r2r/sr" in metrics and (out / "checkpoints" / "best.ckpt").is_file()
    state = torch.load(out / "checkpoints" / "last.ckpt", weights_only=False)
    assert 0 < state["optimizer_states"][0]["param_groups"][0]["lr"] < 1e-4  # decaying from the smoke lr


@pytest.mark.slow
def test_multirun_sweeps_seeds(tiny_world, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "samenav.train", "-m", "profile=smoke", "logger=csv", f"data.root={tiny_world}",
         "seed=0,1", "trainer.max_steps=1", "evaluate=false", "torch_threads=1", "~callbacks.progress",
         "trainer.enable_progress_bar=false", f"hydra.sweep.dir={tmp_path}"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    seeds = sorted(read_metrics(tmp_path / str(job) / "metrics.json")["run"]["seed"] for job in (0, 1))
    assert seeds == [0, 1]
