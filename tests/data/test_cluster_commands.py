"""The GPU and SLURM commands of docs/checkpoints.md and docs/tables.md, as far as a machine without CUDA goes.

Each documented ``python -m samenav.train`` / ``samenav.eval`` command that names a GPU trainer, a CUDA device or
the SLURM launcher is composed as its command line would compose it (the data root pointed at the tiny world,
``<partition>`` filled in, a sweep's first value), and every ``KEY=VALUE`` it gives must come out as written, each
config group as the doc says (``trainer=gpu``: one GPU; ``trainer=ddp``: DDP over ``trainer.devices``). The SLURM
launcher composes with its fields where hydra-submitit-launcher (the ``slurm`` extra) is installed; where it is
not, the command fails with one line naming the extra. Without CUDA, ``trainer=gpu`` and ``device=cuda`` stop with
one line and exit status 2 before anything is written.
"""

from __future__ import annotations

import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra.errors import MissingConfigException
from omegaconf import OmegaConf

from samenav.cli import describe_override_error
from samenav.errors import ConfigError
from samenav.train.config import compose_config

ROOT = Path(__file__).resolve().parents[2]
DOCS = ("docs/checkpoints.md", "docs/tables.md")
GPU_WORDS = ("trainer=gpu", "trainer=ddp", "submitit_slurm", "device=cuda")


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # its parent package is not there either
        return False


HAS_SLURM = _installed("hydra_plugins.hydra_submitit_launcher")
SLURM_TARGET = "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"


def documented_commands() -> list[tuple[str, str, list[str]]]:
    """(doc, command, arguments) of every GPU / cluster command in the docs' bash blocks (continued lines joined)."""
    out = []
    for doc in DOCS:
        text = (ROOT / doc).read_text(encoding="utf-8")
        for block in re.findall(r"```bash\n(.*?)```", text, re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.split("  #")[0].strip()
                match = re.match(r"python -m samenav\.(train|eval) (.*)", line)
                if match and any(w in line for w in GPU_WORDS):
                    out.append((doc, match[1], shlex.split(match[2])))
    return out


COMMANDS = documented_commands()


def test_the_docs_show_gpu_and_cluster_commands() -> None:
    """The scan finds them (a doc rewritten so that it finds none would make the test below vacuous)."""
    found = {(doc, cmd) for doc, cmd, _ in COMMANDS}
    assert {("docs/checkpoints.md", "train"), ("docs/checkpoints.md", "eval"), ("docs/tables.md", "train")} <= found
    assert sum("hydra/launcher=submitit_slurm" in args for _, _, args in COMMANDS) >= 2


def _as_run(args: list[str], root: Path) -> list[str]:
    """The overrides the command line composes: ``-m`` dropped, a sweep's first value, placeholders filled in."""
    out = []
    for arg in args:
        if arg == "-m":
            continue
        key, _, value = arg.partition("=")
        value = value.replace("/path/to/data", str(root)).replace("<partition>", "gpu_partition")
        if "," in value and not value.startswith("["):
            value = value.split(",")[0]  # the sweep's first job
        out.append(f"{key}={value}")
    return out


def _is_group(key: str) -> bool:
    """``profile``, ``trainer``, ``data/layout``, ``hydra/launcher``, ``+experiment``: a config group, not a key."""
    from samenav import CONF_DIR

    key = key.lstrip("+")
    return "/" in key or (CONF_DIR / key).is_dir()


def _value(text: str) -> object:
    return OmegaConf.create({"v": text}).v if not text.isdigit() else int(text)


@pytest.mark.parametrize(("doc", "command", "args"), COMMANDS, ids=[f"{d}:{c}:{i}" for i, (d, c, _) in
                                                                    enumerate(COMMANDS)])  # fmt: skip
def test_each_gpu_command_composes_to_what_the_doc_says(doc: str, command: str, args: list[str], tiny_world: Path,
                                                         tmp_path: Path) -> None:  # fmt: skip
    overrides = _as_run(args, tiny_world)
    launcher = [o for o in overrides if o.startswith(("hydra/launcher=", "hydra.launcher."))]
    if launcher and not HAS_SLURM:
        with pytest.raises(MissingConfigException) as err:  # what the command line shows as one line
            compose_config(command, overrides, tmp_path)
        line = describe_override_error(err.value, overrides)
        assert line == ("override 'hydra/launcher=submitit_slurm': hydra/launcher option 'submitit_slurm' comes with "
                        "a Hydra plugin that is not installed: pip install -e \".[slurm]\"")  # fmt: skip
        overrides = [o for o in overrides if o not in launcher]  # the rest of the command still composes
    cfg = compose_config(command, overrides, tmp_path)
    for override in overrides:
        key, _, value = override.partition("=")
        if _is_group(key):
            continue  # checked below
        assert OmegaConf.select(cfg, key) == _value(value), (doc, override)
    groups = dict(o.lstrip("+").split("=", 1) for o in overrides if _is_group(o.split("=")[0]))
    if command == "train":
        assert cfg.profile_name == groups.get("profile", cfg.profile_name)
        trainer = groups.get("trainer")
        if trainer == "gpu":
            assert cfg.trainer.accelerator == "gpu" and cfg.trainer.devices == 1
        elif trainer == "ddp":
            assert cfg.trainer.strategy == "ddp" and cfg.trainer.devices == _value(
                next(o.split("=")[1] for o in overrides if o.startswith("trainer.devices=")))
        if "data/layout" in groups:
            assert cfg.data.layout.name == groups["data/layout"]
        if "init_from" in dict(o.split("=", 1) for o in overrides):
            assert cfg.init_from.endswith(".pt")
    else:
        assert cfg.device == "cuda" and cfg.ckpt.endswith(".pt")
    if launcher and HAS_SLURM:
        assert cfg.hydra.launcher._target_ == SLURM_TARGET
        assert cfg.hydra.launcher.partition == "gpu_partition" and cfg.hydra.launcher.timeout_min == 1440


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the machine without CUDA")
def test_trainer_gpu_without_cuda_is_one_line_and_exit_2(tiny_world: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "samenav.train", "profile=smoke", "logger=csv", "trainer=gpu",
                           f"data.root={tiny_world}", f"hydra.run.dir={run}"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: trainer.accelerator=gpu but torch sees no CUDA device") and "trainer=cpu" in last
    assert "Traceback" not in proc.stderr
    assert not run.exists() or not any(run.rglob("*"))  # nothing written: no checkpoint, metrics or log


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the machine without CUDA")
def test_eval_device_cuda_without_cuda_stops_before_reading(tiny_world: Path, tmp_path: Path) -> None:
    from samenav.eval import evaluate

    cfg = compose_config("eval", ["profile=smoke", f"data.root={tiny_world}", f"ckpt={tmp_path / 'same.pt'}",
                                  "device=cuda"], tmp_path / "run")  # fmt: skip
    with pytest.raises(ConfigError, match=r"^device=cuda but torch sees no CUDA device .*device=cpu"):
        evaluate(cfg)  # the checkpoint (absent here) is not even opened
    assert not (tmp_path / "run").exists()
