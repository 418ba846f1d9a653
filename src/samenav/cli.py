"""Command-line plumbing shared by the entry points: Hydra commands with the project's exit codes (0 done, 2 user
error, 3 divergence; docs/runs.md), one line for an override Hydra cannot apply, and ``key=value`` arguments of
the commands that are not Hydra apps."""

from __future__ import annotations

import os
import re
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import hydra
from omegaconf import DictConfig

from samenav import CONF_DIR

FULL_ERROR = "HYDRA_FULL_ERROR"  # Hydra re-raises instead of printing its own (multi-line) report when it is set
# Config-group options that a Hydra plugin brings, and the extra of pyproject.toml that installs it
PLUGIN_OPTIONS = {"hydra/launcher": {"submitit_slurm": "slurm", "submitit_local": "slurm"}}


def _first_line(err: BaseException | None) -> str:
    text = str(err).strip() if err is not None else ""
    return text.splitlines()[0].strip() if text else type(err).__name__


def _override_key(override: str) -> str:
    """``+a.b@pkg=v`` -> ``a.b``: the key or group an override names, as Hydra's messages quote it."""
    return override.split("=", 1)[0].lstrip("+~").split("@", 1)[0]


def _named(overrides: Sequence[str], key: str) -> str:
    """The override as the user typed it that names ``key`` (``key`` itself if none does)."""
    return next((o for o in overrides if _override_key(o) == key), key)


def describe_override_error(err: BaseException, overrides: Sequence[str]) -> str:
    """One line for a config Hydra could not compose: the override at fault and what was expected.

    Hydra's own report spans several lines (the message, the OmegaConf cause with its ``full_key`` and
    ``object_type``, a search path, a hint about ``HYDRA_FULL_ERROR``); a user needs which argument and why."""
    from hydra.errors import MissingConfigException, OverrideParseException
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    first, cause = _first_line(err), err.__cause__
    if isinstance(err, OverrideParseException):
        text = " ".join(line.strip() for line in str(err.message).splitlines()
                        if line.strip() and not line.startswith("See "))  # fmt: skip
        return f"override {err.override!r}: expected GROUP=OPTION or KEY=VALUE ({text})"
    if isinstance(err, MissingConfigException) and err.missing_cfg_file and "/" in err.missing_cfg_file:
        group, option = err.missing_cfg_file.rsplit("/", 1)
        extra = PLUGIN_OPTIONS.get(group, {}).get(option)
        if extra is not None:
            return (f"override {_named(overrides, group)!r}: {group} option {option!r} comes with a Hydra plugin "
                    f"that is not installed: pip install -e \".[{extra}]\"")
        if err.options:
            return (f"override {_named(overrides, group)!r}: {group} has no option {option!r}; expected one of "
                    f"{', '.join(err.options)}")
        return f"override {_named(overrides, group)!r}: {group} has no option {option!r}"
    patterns: list[tuple[str, Callable[[re.Match[str]], str]]] = [
        (r"Could not override '(.+)'\.", lambda m: (
            f"override {_named(overrides, m[1])!r}: the config has no key {m[1]!r} (a new key needs "
            f"+{_named(overrides, m[1]).lstrip('+')})" if isinstance(cause, ConfigKeyError | ConfigAttributeError)
            else f"override {_named(overrides, m[1])!r}: {_first_line(cause)}")),
        (r"Could not delete from config\. '(.+)' does not exist\.",
         lambda m: f"override {_named(overrides, m[1])!r}: the config has no key {m[1]!r} to delete"),
        (r"Could not append to config\. An item is already at '(.+)'\.",
         lambda m: f"override {_named(overrides, m[1])!r}: the config already has {m[1]!r}; expected "
                   f"{_named(overrides, m[1]).lstrip('+')} to set it"),
        (r"Ambiguous value for argument '(.+)'",
         lambda m: f"override {m[1]!r}: a comma-separated value is a sweep; expected -m to sweep it, or "
                   "[a,b] for a list"),
        (r"Error merging override (.+)", lambda m: f"override {m[1]!r}: {_first_line(cause)}"),
    ]  # fmt: skip
    for pattern, say in patterns:
        match = re.match(pattern, first)
        if match:
            return say(match)
    return first if cause is None else f"{first}: {_first_line(cause)}"


def is_config_error(err: BaseException) -> bool:
    """Whether ``err`` says the config cannot be composed from these overrides (Hydra's or OmegaConf's errors)."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    return isinstance(err, HydraException | OmegaConfBaseException)


@contextmanager
def _env(name: str, value: str | None) -> Iterator[None]:
    """``os.environ[name]`` set to ``value`` (removed for None) inside the block, as it was afterwards."""
    before = os.environ.get(name)
    try:
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
        yield
    finally:
        if before is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = before


def hydra_command(config_name: str, body: Callable[[DictConfig], int | None],
                  config_path: Path | None = None) -> Callable[[], None]:
    """A Hydra entry point on ``conf/<config_name>.yaml`` whose bad overrides print one line and exit 2, as every
    user error does.

    Hydra prints an override it cannot apply as a multi-line report and exits 1, the code of a crash. Outside
    ``body`` Hydra is told to raise instead (``HYDRA_FULL_ERROR``, which a user who set it keeps, with the
    traceback), so the error arrives here whole and :func:`describe_override_error` names the override; inside
    ``body`` (which handles the project's own errors) Hydra reports as the user's environment says. A non-zero code
    ``body`` returns is the command's exit status.
    """
    from samenav.tasks import register_configs

    register_configs()  # the `task` group (step budgets) comes from the task registry, not a YAML copy
    user_value = os.environ.get(FULL_ERROR)

    @hydra.main(config_path=str(config_path or CONF_DIR), config_name=config_name, version_base="1.3")
    def _main(cfg: DictConfig) -> None:
        with _env(FULL_ERROR, user_value):
            code = body(cfg)
        if code:
            sys.exit(code)

    def run() -> None:
        try:
            with _env(FULL_ERROR, "1"):
                _main()
        except Exception as err:
            if not (is_config_error(err) or isinstance(err, OSError)):  # OSError: Hydra making the run folder
                raise
            if user_value:
                traceback.print_exc()
            overrides = [a for a in sys.argv[1:] if not a.startswith("-")]
            if isinstance(err, OSError) and not hasattr(err, "missing_cfg_file"):  # Hydra making the run folder
                message = (f"cannot write {err.filename or 'the run folder'} ({err.strerror or err}); choose a run "
                           "folder with hydra.run.dir=...")
            else:
                message = describe_override_error(err, overrides)
            print(f"error: {message}", file=sys.stderr)
            raise SystemExit(2) from None

    return run


# -- key=value arguments (the commands that are not Hydra apps) --------------------------------------------------
def command_args(argv: Sequence[str] | None, usage: str, doc: str | None) -> list[str] | None:
    """A command's arguments (``sys.argv[1:]`` unless ``argv`` is given), or None once ``-h`` / ``--help`` has
    printed ``usage`` and the module docstring ``doc`` (the command then exits 0)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in args):
        print(f"{usage}\n\n{(doc or '').strip()}")
        return None
    return args


def parse_key_values(argv: Sequence[str], usage: str, options: Sequence[str],
                     valid: str | None = None) -> tuple[str, dict[str, str]]:  # fmt: skip
    """``ARG key=value ...`` -> ``(ARG, {key: value})``, the arguments of the commands that are not Hydra apps.

    ``options``: the keys the command takes; one ending in ``.`` takes every key below it (``layout.`` takes
    ``layout.views``). A missing ``ARG`` raises ``ValueError(usage)``; an argument that is not ``key=value``, or an
    unknown key, a ``ValueError`` naming it and the valid options (``valid``, default ``options`` joined)."""
    if not argv or "=" in argv[0] or argv[0].startswith("-"):
        raise ValueError(usage)
    shown = valid or ", ".join(options)
    prefixes = tuple(o for o in options if o.endswith("."))
    values: dict[str, str] = {}
    for arg in argv[1:]:
        key, sep, value = arg.partition("=")
        if not sep:
            raise ValueError(f"expected key=value, got {arg!r}; valid options: {shown}")
        if key not in options and not (prefixes and key.startswith(prefixes)):
            raise ValueError(f"unknown option {key!r}; valid options: {shown}")
        values[key] = value
    return argv[0], values


__all__ = ["command_args", "describe_override_error", "hydra_command", "is_config_error", "parse_key_values"]
