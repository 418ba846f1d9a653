"""A bad override is one line naming it and what was expected, exit status 2, for every Hydra command (train, eval,
pretrain) and for ``samenav.tables.reproduce``'s ``train_overrides`` / ``pretrain_overrides``; key=value arguments of
the other commands go through one parser (``samenav.cli.parse_key_values``)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from samenav.cli import describe_override_error, is_config_error, parse_key_values
from samenav.train.config import compose_config

# (override, what the line must say): one of each kind of mistake Hydra reports in several lines
CASES = [
    ("bogus_key=1", "override 'bogus_key=1': the config has no key 'bogus_key' (a new key needs +bogus_key=1)"),
    ("model=nope", "override 'model=nope': model has no option 'nope'; expected one of duet_base, small, tiny"),
    ("moe/routing=bad", "override 'moe/routing=bad': moe/routing has no option 'bad'; expected one of "),
    ("a=[", "override 'a=[': expected GROUP=OPTION or KEY=VALUE (no viable alternative at input '[')"),
    ("model", "override 'model': expected GROUP=OPTION or KEY=VALUE"),
    ("~nokey", "override '~nokey': the config has no key 'nokey' to delete"),
    ("+seed=1", "override '+seed=1': the config already has 'seed'; expected seed=1 to set it"),
    ("seed=1,2", "override 'seed=1,2': a comma-separated value is a sweep; expected -m to sweep it"),
    ("hydra.job.chdir=maybe", "override 'hydra.job.chdir=maybe': Value 'maybe' is not a valid bool"),
]


@pytest.mark.parametrize(("override", "message"), CASES, ids=[c[0] for c in CASES])
def test_each_kind_of_bad_override_is_named_on_one_line(override: str, message: str) -> None:
    with pytest.raises(Exception) as caught:  # Hydra's own exception types, checked below
        compose_config("train", ["profile=smoke", override])
    assert is_config_error(caught.value), type(caught.value)
    line = describe_override_error(caught.value, ["profile=smoke", override])
    assert line.startswith(message) and "\n" not in line, line


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}  # the user's view
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=300,
                          env={**env, "WANDB_MODE": "disabled"})  # fmt: skip


@pytest.mark.parametrize(("module", "override", "message"), [
    ("samenav.train", "bogus_key=1", CASES[0][1]),
    ("samenav.train", "model=nope", CASES[1][1]),
    ("samenav.eval", "moe/routing=bad", CASES[2][1]),
    ("samenav.pretrain", "a=[", CASES[3][1]),
    ("samenav.pretrain", "+seed=1", CASES[6][1]),
])  # fmt: skip
def test_a_hydra_command_prints_one_line_and_exits_2(module: str, override: str, message: str) -> None:
    proc = _run(module, override)
    assert proc.returncode == 2, (module, proc.returncode, proc.stderr[-2000:])
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines == [lines[0]] and lines[0].startswith(f"error: {message}"), proc.stderr[-2000:]
    assert "HYDRA_FULL_ERROR" not in proc.stderr and "Traceback" not in proc.stderr


def test_hydra_full_error_keeps_the_traceback_and_the_exit_status(tmp_path) -> None:
    env = {**os.environ, "HYDRA_FULL_ERROR": "1", "WANDB_MODE": "disabled"}
    proc = subprocess.run([sys.executable, "-m", "samenav.train", "bogus_key=1"], capture_output=True, text=True,
                          timeout=300, env=env, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2 and "Traceback" in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith(f"error: {CASES[0][1]}")


@pytest.mark.parametrize("key", ["train_overrides", "pretrain_overrides"])
def test_reproduce_names_a_bad_training_or_pretraining_override(key, tmp_path, capsys, monkeypatch) -> None:
    from samenav.tables.reproduce import main

    monkeypatch.chdir(tmp_path)
    args = [f"{key}=[bogus_key=1]", "tables=[moe_routing]", "dry_run=true", f"runs_dir={tmp_path / 'runs'}",
            f"results_dir={tmp_path / 'out'}"]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: reproduce: {key}=['bogus_key=1']: {CASES[0][1]}"
    assert not (tmp_path / "runs").exists() and not (tmp_path / "out").exists()


def test_key_value_arguments_have_one_parser() -> None:
    usage = "usage: cmd ROOT [a=X] [b.KEY=X]"
    assert parse_key_values(["root", "a=1", "b.c=2"], usage, ("a", "b.")) == ("root", {"a": "1", "b.c": "2"})
    for argv, message in [([], usage), (["a=1"], usage), (["root", "a"], "expected key=value, got 'a'"),
                          (["root", "c=1"], "unknown option 'c'; valid options: a, b.")]:  # fmt: skip
        with pytest.raises(ValueError, match="^" + message.replace("[", r"\[").replace(".", r"\.")):
            parse_key_values(argv, usage, ("a", "b."))


@pytest.mark.parametrize(("override", "message"), [
    ("trainer.max_steps=abc", "trainer.max_steps='abc': expected int"),
    ("trainer.max_steps=3.5", "trainer.max_steps=3.5: expected int"),  # Lightning itself would take it
    ("trainer.log_every_n_steps=often", "trainer.log_every_n_steps='often': expected int | None"),
])  # fmt: skip
def test_a_trainer_value_of_the_wrong_type_names_its_key(override: str, message: str) -> None:
    from samenav.errors import ConfigError
    from samenav.train.run import instantiate_checked

    cfg = compose_config("train", ["profile=smoke", override])
    with pytest.raises(ConfigError) as caught:
        instantiate_checked(cfg.trainer, "trainer", check_types=True)
    assert str(caught.value) == message


@pytest.mark.parametrize("trainer", ["cpu", "cpu_ddp", "ddp", "default", "gpu"])
@pytest.mark.parametrize("profile", ["smoke", "quick", "full"])
def test_every_shipped_trainer_passes_the_type_check(trainer: str, profile: str) -> None:
    from samenav.train.typecheck import mistyped

    cfg = compose_config("train", [f"profile={profile}", f"trainer={trainer}"])
    assert mistyped(cfg.trainer, "trainer") is None


@pytest.mark.parametrize(("override", "message"), [
    ("optim.lr=abc", "optim.lr='abc': expected float | Tensor"),
    ("optim.weight_decay=none", "optim.weight_decay='none': expected float"),
    ("lr_schedule.warmup_steps=ten", "lr_schedule.warmup_steps='ten': expected int | None"),
])  # fmt: skip
def test_an_optimizer_or_schedule_value_of_the_wrong_type_names_its_key(override: str, message: str) -> None:
    from samenav.train.run import instantiate_checked
    from samenav.train.schedule import check_optimization

    cfg = compose_config("train", ["profile=smoke", override])
    trainer = instantiate_checked(cfg.trainer, "trainer", check_types=True, logger=False,
                                  enable_checkpointing=False)  # fmt: skip
    with pytest.raises(ValueError) as caught:
        check_optimization(cfg.optim, cfg.get("lr_schedule"), trainer)
    assert str(caught.value) == message


def test_a_data_value_of_the_wrong_type_names_its_key(tiny_world) -> None:
    from samenav.errors import ConfigError
    from samenav.train.run import build_datamodule

    cfg = compose_config("train", ["profile=smoke", f"data.root={tiny_world}", "data.batch_size=abc"])
    with pytest.raises(ConfigError) as caught:
        build_datamodule(cfg)
    assert str(caught.value) == "data.batch_size='abc': expected int"
