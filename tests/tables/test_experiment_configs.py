"""conf/experiment/<table>.yaml is the table: its sweep composes exactly the spec's rows, and without -m its own
config is the spec's reference row. Checked by composing the real configs with Hydra (no training)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from hydra import compose, initialize_config_dir
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from samenav.tables.spec import TableSpec, source
from samenav.tasks import register_configs

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "conf"
EXPERIMENTS = ("data_mixture", "moe_routing", "moe_position", "main", "schema", "balance", "continuous")


@pytest.fixture(scope="module")
def hydra_conf():
    register_configs()  # the `task` group comes from the task registry (samenav.tasks)
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        yield


def _compose(overrides: list[str], hydra: bool = False) -> Any:
    return compose("train", overrides=["profile=smoke", *overrides], return_hydra_config=hydra)


def _job_config(overrides: list[str]) -> str:
    """The job's config without the hydra node, unresolved, as canonical YAML (hashable, diff-friendly)."""
    cfg = _compose(overrides)
    return OmegaConf.to_yaml(cfg, resolve=False, sort_keys=True)


def sweep_jobs(experiment: str) -> list[list[str]]:
    """The override lists that ``python -m samenav.train -m +experiment=<experiment>`` launches, one per job."""
    params = _compose([f"+experiment={experiment}"], hydra=True).hydra.sweeper.params or {}
    parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    batches = BasicSweeper.split_arguments(parsed, None)
    return [[f"+experiment={experiment}", *job] for batch in batches for job in batch]


def spec_row_config(specs: dict[str, TableSpec], table: str, row_id: str) -> str:
    """What a spec row trains: its source row's experiment + overrides (reused rows point at another table)."""
    src = source(specs[table], specs[table].row(row_id))
    assert src is not None
    spec, row = specs[src[0]], specs[src[0]].row(src[1])
    return _job_config([f"+experiment={spec.experiment}", *row.overrides])


def test_every_run_table_has_an_experiment_config(specs: dict[str, TableSpec]) -> None:
    assert {p.stem for p in (CONF / "experiment").glob("*.yaml")} == set(EXPERIMENTS)
    for spec in specs.values():
        assert spec.experiment in EXPERIMENTS, spec.id
    for name in EXPERIMENTS:
        first = (CONF / "experiment" / f"{name}.yaml").read_text().splitlines()[0]
        assert first == "# @package _global_", name


@pytest.mark.slow
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_sweep_runs_exactly_the_tables_rows(hydra_conf, specs: dict[str, TableSpec], experiment: str) -> None:
    """-m composes one job per spec row (reused rows included: the sweep runs the whole table) and nothing else."""
    spec = specs[experiment]
    want = Counter(spec_row_config(specs, experiment, r.id) for r in spec.rows if not r.paper_only)
    got = Counter(_job_config(job) for job in sweep_jobs(experiment))
    assert sum(got.values()) == sum(want.values()) == sum(not r.paper_only for r in spec.rows)
    assert got == want


@pytest.mark.slow
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_without_multirun_the_experiment_is_its_reference_row(hydra_conf, specs, experiment: str) -> None:
    spec = specs[experiment]
    assert spec.reference_row is not None
    assert _job_config([f"+experiment={experiment}"]) == spec_row_config(specs, experiment, spec.reference_row.id)


def test_ablation_tables_share_one_same_run(hydra_conf, specs: dict[str, TableSpec]) -> None:
    """Tables 3, 6, 7 print Table 2's SAME numbers: their reference rows compose to the same config as it."""
    same = spec_row_config(specs, "moe_routing", "same")
    for table in ("moe_position", "schema", "balance"):
        assert _job_config([f"+experiment={table}"]) == same, table
    cfg = _compose(["+experiment=moe_routing"])
    assert {t for t, r in cfg.data.train_tasks.items() if r > 0} == {"r2r", "reverie", "objnav"}
    assert (cfg.moe.routing, cfg.moe.position, cfg.moe.balance_coef, cfg.algo.name) == ("multi", "query", 0.8, "dagger")


def test_row_overrides_change_what_the_paper_changes(hydra_conf) -> None:
    mix = _compose(["+experiment=data_mixture", "data.train_tasks.reverie=0"])
    assert {t for t, r in mix.data.train_tasks.items() if r > 0} == {"r2r", "objnav"}
    assert list(mix.data.val_tasks) == ["r2r", "reverie", "objnav"]  # every row is evaluated on all three
    assert mix.moe.routing == "none"
    wo = _compose(["+experiment=moe_routing", "init_from=null", "model.text_init=null"])
    assert wo.model.text_init is None and wo.init_from is None and wo.moe.routing == "multi"
    main = _compose(["+experiment=main"])
    assert {t for t, r in main.data.train_tasks.items() if r > 0} == {
        "scalevln", "r2r", "rxr_en", "cvdn", "reverie", "soon", "objnav"
    }  # fmt: skip
