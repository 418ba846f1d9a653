"""Routing statistics: which experts each task chose at each navigation step (logged and drawn as figures)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from samenav.data.episode import task_id
from samenav.models.inputs import RoutingInfo
from samenav.train.routing_stats import RoutingStats


def route(idx: list[list[int]], num_experts: int = 4, mask: list[bool] | None = None) -> RoutingInfo:
    topk = torch.tensor(idx)
    return RoutingInfo(
        probs=torch.full((len(idx), num_experts), 1.0 / num_experts),
        topk_idx=topk,
        topk_weight=torch.full(topk.shape, 1.0 / topk.shape[1]),
        mask=None if mask is None else torch.tensor(mask),
    )


def test_per_sample_decisions_are_counted_per_task_and_step() -> None:
    stats = RoutingStats()
    r2r, soon = task_id("r2r"), task_id("soon")
    tasks = torch.tensor([r2r, r2r, soon])
    everyone = torch.ones(3, dtype=torch.bool)
    steps = [{"local": route([[0, 1], [0, 2], [3, 1]])}, {}, {"local": route([[2, 3], [2, 3], [2, 3]])}]
    stats.add(steps, [everyone] * 3, tasks)
    assert stats.counts["r2r"]["local"][0].tolist() == [2, 1, 1, 0]
    assert stats.counts["soon"]["local"][0].tolist() == [0, 1, 0, 1]
    assert stats.counts["r2r"]["local"][1].sum() == 0  # nothing routed at step 1
    assert stats.counts["r2r"]["local"][2].tolist() == [0, 0, 2, 2]
    assert stats.usage()["r2r"]["local"].tolist() == [0.25, 0.125, 0.375, 0.25]


def test_finished_elements_and_padding_tokens_are_not_counted() -> None:
    stats = RoutingStats()
    tasks = torch.tensor([task_id("r2r"), task_id("cvdn")])
    stats.add([{"global": route([[0, 1], [2, 3]])}], [torch.tensor([True, False])], tasks)
    assert "cvdn" not in stats.counts
    assert stats.counts["r2r"]["global"][0].tolist() == [1, 1, 0, 0]
    # token routing: 3 tokens per sample, the last token of sample 0 is padding
    tokens = route([[0, 1], [0, 1], [3, 2], [1, 2], [1, 2], [1, 2]], mask=[True, True, False, True, True, True])
    stats = RoutingStats()
    stats.add([{"local/0": tokens}], [torch.tensor([True, True])], tasks)
    assert stats.counts["r2r"]["local/0"][0].tolist() == [2, 2, 0, 0]
    assert stats.counts["cvdn"]["local/0"][0].tolist() == [0, 3, 3, 0]


def test_merge_adds_counts_as_across_ranks() -> None:
    tasks = torch.tensor([task_id("r2r")])
    a, b = RoutingStats(), RoutingStats()
    a.add([{"local": route([[0, 1]])}], [torch.tensor([True])], tasks)
    b.add([{"local": route([[0, 2]])}, {"local": route([[3, 2]])}], [torch.tensor([True])] * 2, tasks)
    merged = a.merge(b)
    assert merged.counts["r2r"]["local"][:2].tolist() == [[2, 1, 1, 0], [0, 0, 1, 1]]


def test_scalars_and_json_for_loggers_and_figures() -> None:
    stats = RoutingStats()
    stats.add([{"local": route([[0, 1]] * 2)}], [torch.tensor([True, True])], torch.tensor([task_id("r2r")] * 2))
    logs = stats.scalars("routing/val")
    assert logs["routing/val/r2r/local/expert0"] == 0.5 and logs["routing/val/r2r/local/expert3"] == 0.0
    assert logs["routing/val/r2r/local/entropy"] == pytest.approx(np.log(2))
    assert stats.to_json() == {"r2r": {"local": {"per_step": [[2, 2, 0, 0]], "usage": [0.5, 0.5, 0.0, 0.0]}}}


def test_routing_rows_that_fit_no_batch_layout_are_an_error() -> None:
    with pytest.raises(ValueError, match="5 routing rows for a batch of 2"):
        RoutingStats().add([{"local": route([[0, 1]] * 5)}], [torch.tensor([True, True])], torch.tensor([0, 1]))
