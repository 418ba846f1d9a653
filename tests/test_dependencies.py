"""pyproject.toml declares what the code imports, and nothing it does not use, so a fresh install runs.

* every third-party package ``src/samenav`` imports at module level is a core dependency (one imported inside a
  function may come from an extra instead: it is only needed when that feature is used);
* every core dependency is imported by ``src/samenav`` or is used by name from a config (``USED_WITHOUT_IMPORT``);
* ``tests/`` and ``benchmarks/`` import only core dependencies and the ``dev`` extra (with the extras it names).
"""

from __future__ import annotations

import ast
import importlib.metadata
import importlib.util
import re
import sys
import tomllib
from collections.abc import Iterator
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]

# core dependencies that no ``import`` names, and where they are used
USED_WITHOUT_IMPORT = {
    "wandb": "the default logger: conf/logger/wandb.yaml builds Lightning's WandbLogger, which imports wandb",
}
# optional modules no pip package provides, imported only inside a function that names them when they are missing
NOT_ON_PIP = {
    "habitat_sim": "Habitat's simulator (conda / source builds): samenav.sim.continuous.habitat.require_habitat_sim",
}


def _name(requirement: str) -> str:
    """The normalised distribution name of a requirement string (``"hydra-core>=1.3"`` -> ``"hydra-core"``)."""
    name = re.match(r"[A-Za-z0-9._-]+", requirement)
    assert name, requirement
    return re.sub(r"[-_.]+", "-", name.group(0)).lower()


def _extra(name: str) -> set[str]:
    """The distributions of one extra, following ``samenav[other]`` references."""
    out: set[str] = set()
    for req in PYPROJECT["optional-dependencies"][name]:
        ref = re.fullmatch(r"samenav\[([a-z0-9_-]+)\]", req)
        out |= _extra(ref.group(1)) if ref else {_name(req)}
    return out


CORE = {_name(r) for r in PYPROJECT["dependencies"]}
EXTRAS = {name: _extra(name) for name in PYPROJECT["optional-dependencies"]}


def _imports(root: Path) -> Iterator[tuple[str, Path, bool]]:
    """(top-level module, file, at module level?) of every absolute import under ``root``."""
    local = {p.stem for p in root.rglob("*.py")} | {p.name for p in root.rglob("*") if p.is_dir()}
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        in_function = {id(n) for f in ast.walk(tree) if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef)
                       for n in ast.walk(f) if n is not f}  # fmt: skip
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in NOT_ON_PIP:
                    assert id(node) in in_function, f"{path}: {top} ({NOT_ON_PIP[top]}) imported at module level"
                elif top not in sys.stdlib_module_names and top != "samenav" and top not in local:
                    yield top, path, id(node) not in in_function


@cache
def _providers() -> dict[str, list[str]]:
    """Top-level module -> installed distributions (one scan of site-packages: it takes seconds)."""
    return dict(importlib.metadata.packages_distributions())


def _distribution(module: str, where: Path) -> str:
    dists = _providers().get(module)
    assert dists, f"{where.relative_to(ROOT)} imports {module!r}, which no installed distribution provides"
    return _name(dists[0])


def test_every_third_party_import_of_the_package_is_declared() -> None:
    problems = []
    for module, path, module_level in _imports(ROOT / "src" / "samenav"):
        dist = _distribution(module, path)
        optional = any(dist in deps for name, deps in EXTRAS.items() if name != "dev")
        if dist not in CORE and (module_level or not optional):
            problems.append(f"{path.relative_to(ROOT)}: imports {module} ({dist}), not a core dependency of "
                            f"pyproject.toml{'' if module_level or optional else ' nor of an extra'}")
    assert not problems, "\n".join(problems)


def test_every_core_dependency_is_used() -> None:
    imported = {_distribution(m, p) for m, p, _ in _imports(ROOT / "src" / "samenav")}
    unused = sorted(CORE - imported - set(USED_WITHOUT_IMPORT))
    assert not unused, f"core dependencies that src/samenav never imports (move them to an extra): {unused}"
    assert set(USED_WITHOUT_IMPORT) <= CORE, "USED_WITHOUT_IMPORT names a package that is no core dependency"


def test_tests_and_benchmarks_need_only_core_and_dev() -> None:
    allowed = CORE | EXTRAS["dev"]
    problems = [f"{p.relative_to(ROOT)}: imports {m} ({d}), neither core nor in the dev extra"
                for folder in ("tests", "benchmarks") for m, p, _ in _imports(ROOT / folder)
                if (d := _distribution(m, p)) not in allowed]  # fmt: skip
    assert not problems, "\n".join(problems)


def test_networkx_is_no_core_dependency_and_optional_loggers_have_an_extra() -> None:
    assert "networkx" not in CORE and "networkx" in EXTRAS["bench"] <= EXTRAS["dev"]
    assert "tensorboard" in EXTRAS["tensorboard"]
    for option in ("tensorboard", "many"):
        assert 'pip install -e ".[tensorboard]"' in (ROOT / "conf" / "logger" / f"{option}.yaml").read_text()


def test_a_logger_without_its_optional_package_is_one_config_error_naming_the_extra(tmp_path: Path) -> None:
    import pytest
    from omegaconf import OmegaConf

    from samenav.errors import ConfigError
    from samenav.train.run import instantiate_checked

    if importlib.util.find_spec("tensorboard") or importlib.util.find_spec("tensorboardX"):
        pytest.skip("tensorboard is installed here")
    node = OmegaConf.load(ROOT / "conf" / "logger" / "tensorboard.yaml").tensorboard
    node.save_dir = str(tmp_path)
    with pytest.raises(ConfigError, match=r'^logger.tensorboard: .*pip install -e "\.\[tensorboard\]"$') as err:
        instantiate_checked(node, "logger.tensorboard")
    assert "\n" not in str(err.value)
