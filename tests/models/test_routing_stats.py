"""Routing statistics: which experts each task chose at each navigation step."""

from __future__ import annotations

import json

import pytest
import torch
from model_helpers import make_batch, run_step

from samenav.data.episode import task_id
from samenav.models import RoutingInfo, RoutingStats


def route(idx: list[list[int]], num_experts: int = 4, mask: list[bool] | None = None) -> RoutingInfo:
    topk = torch.tensor(idx)
    return RoutingInfo(probs=torch.full((len(idx), num_experts), 1.0 / num_experts), topk_idx=topk,
                       topk_weight=torch.full(topk.shape, 1.0 / topk.shape[1]),
                       mask=None if mask is None else torch.tensor(mask))


def test_per_sample_decisions_are_counted_per_task_and_step() -> None:
    stats = RoutingStats()
    r2r, soon = task_id("r2r"), task_id("soon")
    tasks = torch.tensor([r2r, r2r, soon])
    stats.update({"local": route([[0, 1], [0, 2], [3, 1]])}, tasks, step=0)
    stats.update({"local": route([[2, 3], [2, 3], [2, 3]])}, tasks, step=2)
    c = stats.counts("local")
    assert c.shape == (8, 3, 4)
    assert c[r2r, 0].tolist() == [2, 1, 1, 0] and c[soon, 0].tolist() == [0, 1, 0, 1]
    assert c[:, 1].sum() == 0  # nothing at step 1
    assert c[r2r, 2].tolist() == [0, 0, 2, 2]
    assert stats.frequencies("local")[r2r, 0].tolist() == [0.5, 0.25, 0.25, 0.0]


def test_finished_elements_and_padding_tokens_are_not_counted() -> None:
    stats = RoutingStats()
    tasks = torch.tensor([0, 1])
    stats.update({"global": route([[0, 1], [2, 3]])}, tasks, step=0, active=torch.tensor([True, False]))
    # token routing: 3 tokens per sample, the last token of sample 0 is padding
    stats.update({"global.0": route([[0, 1]] * 6, mask=[True, True, False, True, True, True])}, tasks, step=0)
    assert stats.counts("global")[:, 0].sum(0).tolist() == [1, 1, 0, 0]
    tokens = stats.counts("global.0")[:, 0]
    assert tokens[0].tolist() == [2, 2, 0, 0] and tokens[1].tolist() == [3, 3, 0, 0]


def test_a_decision_count_that_does_not_fit_the_batch_fails() -> None:
    with pytest.raises(ValueError, match="'local'"):
        RoutingStats().update({"local": route([[0, 1]] * 5)}, torch.tensor([0, 1]), step=0)


def test_merge_adds_counts_and_scalars_export_shares_for_logging() -> None:
    a, b = RoutingStats(), RoutingStats()
    a.update({"local": route([[0, 1]])}, torch.tensor([0]), step=0)
    b.update({"local": route([[0, 2]])}, torch.tensor([0]), step=3)
    a.merge(b)
    assert a.counts("local")[0].sum(0).tolist() == [2, 1, 1, 0]
    scalars = a.scalars()
    assert scalars["routing/local/r2r/expert_0"] == 0.5 and scalars["routing/local/r2r/expert_2"] == 0.25
    assert not any("/rxr_en/" in k for k in scalars)
    assert json.loads(json.dumps(a.to_dict()))["routers"]["local"][0][3] == [1, 0, 1, 0]


def test_a_policy_steps_routing_feeds_the_statistics(tiny_policy) -> None:  # type: ignore[no-untyped-def]
    policy = tiny_policy("multi", num_experts=4).eval()
    batch = make_batch(batch=3)
    out, _ = run_step(policy, batch)
    stats = RoutingStats()
    stats.update(out.routing, batch.text.task_ids, step=0)
    assert set(stats.routers) == {"global", "local"}
    assert stats.counts("global").sum() == 3 * 2  # three samples, top-2
    for t in batch.text.task_ids.unique():
        chosen = out.routing["local"].topk_idx[batch.text.task_ids == t].flatten()
        assert stats.counts("local")[t, 0].tolist() == torch.bincount(chosen, minlength=4).tolist()
