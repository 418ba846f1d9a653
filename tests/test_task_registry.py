"""The task registry is the one place a task is declared: no other module or config lists tasks or their budgets,
the derived views follow it, and the ids the checkpoints index stay where they were."""

from __future__ import annotations

import ast
import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from samenav import tasks
from samenav.tasks import TaskSpec, get_task, num_tasks, register_task, unregister_task

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "samenav"
CONF = ROOT / "conf"
BUDGET_KEYS = {"max_steps_train", "max_steps_eval", "max_instr_len"}  # per-task budgets (trainer.max_steps is not)
# Collections of task names that are not a task list, each with why it may stay where it is.
ALLOWED: dict[tuple[str, str], str] = {
    ("world/config.py", "instructions_per_path"): "a world preset value: it is written into every world.json and "
    "changing where it lives would make every generated world stale",
}


def task_names_in(node: ast.AST) -> list[str]:
    """The registered task names a tuple / list / set literal holds, or a dict literal's keys."""
    if isinstance(node, ast.Dict):
        items: list[Any] = node.keys
    elif isinstance(node, ast.Tuple | ast.List | ast.Set):
        items = node.elts
    else:
        return []
    return [i.value for i in items if isinstance(i, ast.Constant) and i.value in tasks.TASKS]


def _assigned_name(tree: ast.AST, node: ast.AST) -> str:
    """The variable, field or keyword a literal is bound to (for the allow-list)."""
    for parent in ast.walk(tree):
        for child in ast.iter_child_nodes(parent):
            if child is node or node in list(ast.walk(child)):
                if isinstance(parent, ast.Assign | ast.AnnAssign):
                    targets = parent.targets if isinstance(parent, ast.Assign) else [parent.target]
                    for t in targets:
                        if isinstance(t, ast.Name):
                            return t.id
                if isinstance(parent, ast.keyword) and parent.arg:
                    return parent.arg
    return ""


def source_task_lists() -> Iterator[tuple[str, int, str, list[str]]]:
    """(file, line, bound name, names) of every literal with 3 or more task names in src/, outside tasks.py."""
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        if rel == "tasks.py":
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = task_names_in(node)
            if len(set(names)) >= 3:
                yield rel, node.lineno, _assigned_name(tree, node), names


def yaml_task_collections(node: Any, where: str) -> Iterator[tuple[str, Any]]:
    """(key path, collection) of every mapping keyed by, or list of, 3 or more task names in a YAML document."""
    if isinstance(node, dict):
        if sum(k in tasks.TASKS for k in node) >= 3:
            yield where, {k: node[k] for k in sorted(node)}
        for k, v in node.items():
            yield from yaml_task_collections(v, f"{where}.{k}")
    elif isinstance(node, list) and sum(isinstance(v, str) and v in tasks.TASKS for v in node) >= 3:
        yield where, sorted(node)


def yaml_keys(node: Any) -> Iterator[str]:
    if isinstance(node, dict):
        for k, v in node.items():
            yield str(k)
            yield from yaml_keys(v)
    elif isinstance(node, list):
        for v in node:
            yield from yaml_keys(v)


def conf_documents() -> Iterator[tuple[str, Any]]:
    for path in sorted(CONF.rglob("*.yaml")):
        yield path.relative_to(CONF).as_posix(), yaml.safe_load(path.read_text())


# -- one declaration -----------------------------------------------------------------------------------------------
def test_no_module_lists_tasks_outside_the_registry() -> None:
    found = [(f, line, name, names) for f, line, name, names in source_task_lists() if (f, name) not in ALLOWED]
    assert not found, "task lists outside samenav/tasks.py (derive them from the registry): " + "; ".join(
        f"{f}:{line} {name or '<literal>'} {names}" for f, line, name, names in found)
    # the allow-list names only literals that exist: a stale entry would hide nothing and mislead
    present = {(f, name) for f, _, name, _ in source_task_lists()}
    assert set(ALLOWED) <= present


def test_no_config_repeats_a_task_list_or_holds_a_budget() -> None:
    seen: dict[str, str] = {}
    for rel, doc in conf_documents():
        budgets = BUDGET_KEYS & set(yaml_keys(doc))
        assert not budgets, f"conf/{rel}: {sorted(budgets)} are the task registry's (TaskSpec), not a config's"
        for where, collection in yaml_task_collections(doc, rel):
            key = repr(collection)
            assert key not in seen, f"conf/{where} repeats conf/{seen[key]}: write a task list once and extend it"
            seen[key] = where
            names = collection if isinstance(collection, list) else list(collection)
            assert sorted(names) != sorted(tasks.TASKS), f"conf/{where} lists every task: derive it from the registry"


def test_the_table_experiments_extend_the_ablation_base() -> None:
    """The ablation tables take their task mixture from one place (base/ablation -> data=r2r_reverie_objnav)."""
    for name in ("moe_routing", "moe_position", "schema", "balance", "data_mixture"):
        doc = yaml.safe_load((CONF / "experiment" / f"{name}.yaml").read_text())
        assert "base/ablation" in doc["defaults"], name
        assert "train_tasks" not in (doc.get("data") or {}) and "val_tasks" not in (doc.get("data") or {}), name


def test_the_detector_sees_a_repeated_list(tmp_path: Path) -> None:
    """The scans above can fail: a copied ratio dict and a budget table are found."""
    tree = ast.parse('RATIOS = {"r2r": 1, "reverie": 1, "objnav": 1}\nBUDGET = {"r2r": 15, "soon": 20, "cvdn": 30}\n')
    assert [len(task_names_in(n)) for n in ast.walk(tree) if task_names_in(n)] == [3, 3]
    doc = {"data": {"train_tasks": {"r2r": 1, "reverie": 1, "objnav": 1}}, "task": {"r2r": {"max_steps_eval": 15}}}
    assert [w for w, _ in yaml_task_collections(doc, "x.yaml")] == ["x.yaml.data.train_tasks"]
    assert "max_steps_eval" in set(yaml_keys(doc))


# -- the registry's contents and views -----------------------------------------------------------------------------
TODAY = ("r2r", "rxr_en", "reverie", "cvdn", "soon", "objnav", "r2r_ce", "scalevln")  # what checkpoints index


def test_embedding_ids_and_budgets_are_todays() -> None:
    assert list(tasks.TASKS)[: len(TODAY)] == list(TODAY)
    assert {t: tasks.TASK_IDS[t] for t in TODAY} == {"r2r": 0, "rxr_en": 1, "reverie": 2, "cvdn": 3, "soon": 4,
                                                     "objnav": 5, "r2r_ce": 6, "scalevln": 7}  # fmt: skip
    assert num_tasks() == 8
    assert {t: (get_task(t).max_steps_train, get_task(t).max_steps_eval) for t in TODAY} == {
        "r2r": (15, 15), "rxr_en": (20, 30), "reverie": (15, 15), "cvdn": (15, 30), "soon": (15, 20),
        "objnav": (20, 30), "r2r_ce": (20, 20), "scalevln": (15, 15)}  # fmt: skip
    assert {t: tasks.MAX_TOKENS[t] for t in TODAY} == {"r2r": 200, "rxr_en": 250, "reverie": 200, "cvdn": 100,
                                                       "soon": 100, "objnav": 200, "r2r_ce": 200, "scalevln": 200}
    assert set(tasks.GOAL_SET_TASKS) & set(TODAY) == {"reverie", "soon", "cvdn", "objnav"}
    assert set(tasks.OBJECT_TASKS) & set(TODAY) == {"reverie", "soon"}
    assert set(tasks.CONTINUOUS_TASKS) & set(TODAY) == {"r2r_ce"} and list(tasks.TRAIN_ONLY_TASKS) == ["scalevln"]
    for name in tasks.CONTINUOUS_TASKS:  # continuous tasks reuse rows: the embedding keeps its 8 rows
        assert tasks.TASK_IDS[name] < 8, name


def test_every_spec_names_importable_code() -> None:
    from samenav.metrics.evaluate import SCORERS

    for name in tasks.TASKS:
        spec = get_task(name)
        assert callable(tasks.resolve(spec.reader)), name
        assert spec.world is None or callable(tasks.resolve(spec.world)), name
        assert spec.metrics in (*SCORERS, "continuous", None), name


@pytest.fixture
def twin() -> Iterator[TaskSpec]:
    """A continuous ObjectNav twin on ObjectNav's embedding row (as ``objnav_ce`` would be), removed afterwards."""
    spec = dataclasses.replace(get_task("objnav"), name="objnav_twin_test", continuous=True, world=None,
                               world_code=None, metrics="continuous")  # fmt: skip
    register_task(spec)
    try:
        yield spec
    finally:
        unregister_task(spec.name)


def test_a_continuous_twin_shares_its_rows_and_every_view_sees_it(twin: TaskSpec) -> None:
    from samenav.data.episode import TASKS, task_id
    from samenav.data.layout import ANNOTATION_KEYS

    assert num_tasks() == 8 and task_id(twin.name) == task_id("objnav") == 5
    assert twin.name in TASKS and TASKS[-1] == twin.name and twin.name in tasks.CONTINUOUS_TASKS
    assert tasks.MAX_STEPS["eval"][twin.name] == 30 and ANNOTATION_KEYS[twin.name] == "objnav_dir"
    assert twin.name in tasks.GOAL_SET_TASKS and twin.name not in tasks.WORLD_TASKS


def test_registering_checks_the_spec() -> None:
    r2r = get_task("r2r")
    with pytest.raises(ValueError, match="embedding_id 0 is 'r2r'"):
        register_task(dataclasses.replace(r2r, name="r2r_again", world=None, world_code=None))
    with pytest.raises(ValueError, match="registered already"):
        register_task(r2r)
    with pytest.raises(ValueError, match="max_steps_eval must be an int >= 1"):
        dataclasses.replace(r2r, max_steps_eval=0)
    with pytest.raises(ValueError, match="goal must be"):
        dataclasses.replace(r2r, goal="nearest")
    with pytest.raises(ValueError, match="unknown task 'nope'; valid tasks: r2r, rxr_en"):
        get_task("nope")
    assert "r2r_again" not in tasks.TASKS


def test_configs_are_derived_from_the_registry() -> None:
    from omegaconf import OmegaConf

    from samenav.models.config import build_policy, load_model_config
    from samenav.train.config import compose_config

    cfg = compose_config("train", ["profile=smoke"], ROOT / "outputs" / "unused")
    assert OmegaConf.to_container(cfg.task) == tasks.step_budget_config()
    assert cfg.model.num_tasks == num_tasks() == 8
    for preset in ("tiny", "small", "duet_base"):
        assert load_model_config(preset).num_tasks == 8, preset
    policy = build_policy("tiny", {"routing": "task", "position": "query", "num_experts": 2, "top_k": 1})
    rows = [m.num_embeddings for n, m in policy.named_modules() if n.endswith("task_embedding")]
    assert rows and set(rows) == {8}
