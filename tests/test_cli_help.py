"""Every command of ``python -m samenav`` answers ``--help`` with a usage line and exit status 0.

The commands are those the listing finds (``samenav.__main__.commands``), so a new command is checked without being
added here. Each runs in a subprocess, as a user runs it; the Hydra ones import torch, a few seconds each.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from samenav.__main__ import Command, commands, main, summary

COMMANDS = commands()
EXPECTED = {"samenav.train", "samenav.eval", "samenav.score", "samenav.convert", "samenav.world", "samenav.world.stats",
            "samenav.world.plot", "samenav.models.params", "samenav.tables.reproduce"}  # fmt: skip


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "HYDRA_FULL_ERROR": "1", "WANDB_MODE": "disabled"}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120, env=env)


def test_the_listing_finds_every_command_with_a_summary() -> None:
    found = {c.module for c in COMMANDS}
    assert found >= EXPECTED, f"missing from python -m samenav: {sorted(EXPECTED - found)}"
    assert "samenav" not in found  # the listing does not list itself
    for c in COMMANDS:
        assert len(c.summary.split()) >= 3 and c.summary.endswith((".", "!", "?")), (c.module, c.summary)
        assert "python -m" not in c.summary and "``" not in c.summary, (c.module, c.summary)


def test_python_m_samenav_lists_one_line_per_command() -> None:
    out = _run("-m", "samenav")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: python -m samenav")
    for c in COMMANDS:
        lines = [line for line in out.stdout.splitlines() if line.split()[:3] == ["python", "-m", c.module]]
        assert len(lines) == 1 and c.summary in lines[0], (c.module, out.stdout)


def test_python_m_samenav_refuses_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'train'" in err


def test_summary_skips_the_usage_line() -> None:
    doc = "``python -m samenav.x a=b``\n\nRuns the thing, then stops. More text.\n"
    assert summary(doc) == "Runs the thing, then stops."
    assert summary("Score a file: ``python -m samenav.score --preds P``.\n\nDetails.") == "Score a file."
    assert summary("``python -m samenav.y`` — train it (default: all).") == "Train it (default: all)."
    assert summary(None) == ""


@pytest.mark.parametrize("cmd", COMMANDS, ids=[c.module for c in COMMANDS])
def test_every_command_answers_help(cmd: Command) -> None:
    out = _run("-m", cmd.module, "--help")
    assert out.returncode == 0, f"python -m {cmd.module} --help exited {out.returncode}: {out.stderr[-2000:]}"
    first = out.stdout.lstrip().splitlines()[0] if out.stdout.strip() else ""
    assert first.lower().startswith("usage:") and cmd.module in first, (cmd.module, out.stdout[:500])


def test_params_names_a_bad_override_on_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from samenav.models.params import main as params_main

    with pytest.raises(SystemExit) as exit_info:
        params_main(["model=tiny", "bogus=1"])
    assert exit_info.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "error: Could not override 'bogus'" in last and "Traceback" not in last


@pytest.mark.parametrize("module", ["samenav.train", "samenav.eval", "samenav.pretrain", "samenav.world"])
def test_a_hydra_command_names_a_bad_override_and_exits_2(module: str) -> None:
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}  # the user's view: Hydra's one message
    out = subprocess.run([sys.executable, "-m", module, "bogus_key=1"], capture_output=True, text=True, timeout=120,
                         env={**env, "WANDB_MODE": "disabled"})  # fmt: skip
    assert out.returncode == 2, (module, out.returncode, out.stderr[-1500:])
    assert "bogus_key" in out.stderr and "Traceback" not in out.stderr
