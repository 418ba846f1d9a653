"""One decision of how a task is scored: ``metric_keys`` / ``continuous_rule`` read the task spec, and the scorers
and the run report follow it (a continuous task registered later is scored by its goal type, not by its name)."""

from __future__ import annotations

import dataclasses

import pytest

from samenav.metrics.evaluate import (
    CONTINUOUS_METRIC_KEYS,
    METRIC_KEYS,
    OBJECTNAV_METRIC_KEYS,
    SCORERS,
    continuous_rule,
    metric_keys,
)
from samenav.report.page import metric_order
from samenav.tasks import REGISTRY, get_task, register_task, unregister_task


def test_every_scored_task_has_its_scorers_keys() -> None:
    for name, spec in REGISTRY.items():
        if spec.metrics is None:
            with pytest.raises(ValueError, match=f"{name!r} is never scored"):
                metric_keys(name)
            assert metric_order(name) == ()
            continue
        keys = metric_keys(spec)
        assert keys == metric_keys(name) == metric_order(name)
        if spec.metrics in SCORERS:
            assert keys == SCORERS[spec.metrics].keys == METRIC_KEYS[name]
        else:
            assert spec.continuous and keys in (CONTINUOUS_METRIC_KEYS, OBJECTNAV_METRIC_KEYS)
    assert metric_keys("r2r_ce") == CONTINUOUS_METRIC_KEYS and continuous_rule(get_task("r2r_ce")) == "path"
    assert metric_keys("objnav_ce") == OBJECTNAV_METRIC_KEYS and continuous_rule(get_task("objnav_ce")) == "objectnav"
    # a graph task run in continuous space (ObjectNav zero-shot) is scored as a path there, though its goal is a set
    assert get_task("objnav").goal == "goal_set" and continuous_rule(get_task("objnav")) == "path"


def test_a_continuous_task_added_later_is_scored_by_its_goal_type() -> None:
    spec = dataclasses.replace(get_task("objnav_ce"), name="toy_ce", world=None, world_code=None)
    register_task(spec)
    try:
        assert metric_keys("toy_ce") == metric_order("toy_ce") == OBJECTNAV_METRIC_KEYS
        path_like = dataclasses.replace(spec, goal="path_end")
        assert continuous_rule(path_like) == "path" and metric_keys(path_like) == CONTINUOUS_METRIC_KEYS
    finally:
        unregister_task("toy_ce")
    assert metric_order("toy_ce") == ()  # unknown now: its columns come sorted
