"""Data-parallel training on the CPU (``trainer=cpu_ddp``: ``ddp_spawn``, 2 ranks) is a function of its seed, and a
SIGTERM to it saves ``last.ckpt`` on every rank's agreed step, exits 143 and resumes to the uninterrupted metrics.

Each run is ``python -m samenav.train`` in a subprocess (``fault_run.py``), as a user or a cluster runs it; the
SIGTERM goes to the main process, which under ``ddp_spawn`` runs no rank. Several minutes on a busy 2-core machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from samenav.train.results import EPISODES_FILE, read_episodes, read_metrics

pytestmark = pytest.mark.slow

SCRIPT = Path(__file__).with_name("fault_run.py")
SCHEDULE = ["trainer=cpu_ddp", "trainer.max_steps=4", "trainer.val_check_interval=2",
            "callbacks.last.every_n_train_steps=1", "seed=1"]  # fmt: skip


def launch(run_dir: Path, overrides: list[str], moment: str = "none", step: int = 0,
           *extra: str) -> subprocess.CompletedProcess[str]:  # fmt: skip
    return subprocess.run(
        [sys.executable, str(SCRIPT), moment, str(step), *overrides, *SCHEDULE, f"hydra.run.dir={run_dir}", *extra],
        capture_output=True, text=True, timeout=1200, cwd=run_dir.parent, env={**os.environ, "WANDB_MODE": "disabled"},
    )  # fmt: skip


def scores(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "run"}


@pytest.fixture(scope="module")
def reference(fast_overrides: list[str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("ddp") / "reference"
    proc = launch(run, fast_overrides)
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = read_metrics(run / "metrics.json")
    assert metrics["run"]["status"] == "done" and metrics["run"]["global_step"] == 4
    assert metrics["run"]["batch_size"] == 4  # data.batch_size=2 per rank x 2 ranks
    return run


def test_two_ddp_runs_of_one_seed_give_the_same_metrics_and_episodes(reference, fast_overrides, tmp_path):
    again = tmp_path / "again"
    proc = launch(again, fast_overrides)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert scores(read_metrics(again / "metrics.json")) == scores(read_metrics(reference / "metrics.json"))
    assert read_episodes(again / EPISODES_FILE) == read_episodes(reference / EPISODES_FILE)
    a = torch.load(reference / "checkpoints" / "last.ckpt", weights_only=False)["state_dict"]
    b = torch.load(again / "checkpoints" / "last.ckpt", weights_only=False)["state_dict"]
    assert [k for k in a if not torch.equal(a[k], b[k])] == []  # the same weights, bit for bit


def test_a_sigterm_to_a_ddp_training_saves_last_ckpt_exits_143_and_resumes_exactly(reference, fast_overrides,
                                                                                   tmp_path):  # fmt: skip
    run = tmp_path / "run"
    killed = launch(run, fast_overrides, "sigterm_main", 1)
    assert killed.returncode == 143, killed.stderr[-3000:]
    assert "terminated (SIGTERM); resume with ckpt_path=last" in killed.stderr
    assert read_metrics(run / "metrics.json")["run"]["status"] == "interrupted"
    # the ranks stop together after step 1 (or, if the signal reached them later, after step 2's validation)
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["global_step"] in (1, 2)

    resumed = launch(run, fast_overrides, "none", 0, "ckpt_path=last")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    metrics = read_metrics(run / "metrics.json")
    assert metrics["run"]["status"] == "done" and metrics["run"]["resumed_from"].endswith("last.ckpt")
    assert scores(metrics) == scores(read_metrics(reference / "metrics.json"))
