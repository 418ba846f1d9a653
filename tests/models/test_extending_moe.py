"""``docs/extending.md``, backed: a new routing feature and a new MoE position, each declared here (no source
edit), built into a tiny policy and trained one step on a rollout of the tiny world."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from model_helpers import make_batch, run_step
from torch import Tensor

from samenav.agent.rollout import rollout
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.models import (
    POSITIONS,
    ROUTINGS,
    MoEConfig,
    MoELinear,
    PositionSpec,
    RoutingSpec,
    build_policy,
    export_duet_state_dict,
    load_checkpoint,
)
from samenav.models.config import compose_config
from samenav.models.inputs import TextState
from samenav.models.moe import expert_parameters
from samenav.models.policy import SAMEPolicy
from samenav.models.routing import FEATURE_PARTS, RoutingFeature
from samenav.sim.env import NavBatchEnv
from samenav.sim.features import FeatureStore
from samenav.sim.graph import Connectivity


def _visual_max(text: TextState, visual: Tensor, visual_mask: Tensor) -> Tensor:
    """A toy part: the per-feature maximum over the branch's real tokens."""
    return visual.masked_fill(~visual_mask.unsqueeze(-1), float("-inf")).amax(dim=1)


@pytest.fixture
def toy_routings(monkeypatch: pytest.MonkeyPatch) -> None:
    """The walk-through's feature (the text tokens' mean + task) and one with a new part merged by ``W_m``."""
    monkeypatch.setitem(ROUTINGS, "text_mean_task", RoutingSpec(parts=("text_mean",), task=True))
    monkeypatch.setitem(FEATURE_PARTS, "visual_max", _visual_max)
    monkeypatch.setitem(ROUTINGS, "max_cls", RoutingSpec(parts=("visual_max", "cls")))


@pytest.fixture
def out_position(monkeypatch: pytest.MonkeyPatch) -> None:
    """Experts for the cross-attention's output projection ``W_o``; a token router reads the visual tokens."""
    monkeypatch.setitem(POSITIONS, "out", PositionSpec(replaces=("out",), tokens="visual"))


@pytest.fixture(scope="module")
def world(tiny_world: Path) -> tuple[NavBatchEnv, list]:
    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    env = NavBatchEnv(graphs, FeatureStore(layout.path("view_features")))
    return env, read_episodes("r2r", "train", layout, graphs=graphs)[:2]


def train_one_step(policy: SAMEPolicy, world: tuple[NavBatchEnv, list]) -> tuple[float, dict[str, Tensor]]:
    """One DAgger-style step (teacher rollout, L = L_nav + lambda L_balance, AdamW); returns the balance loss and
    the gradients."""
    env, episodes = world
    policy.train()
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    out = rollout(policy, env, episodes, mode="teacher")
    (out.nav_loss + policy.moe_config.balance_coef * out.balance_loss).backward()
    grads = {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}
    optimizer.step()
    return float(out.balance_loss.detach()), grads


def build(world: tuple[NavBatchEnv, list], routing: str, position: str) -> SAMEPolicy:
    torch.manual_seed(0)
    env, _ = world
    return build_policy("tiny", moe=MoEConfig(routing=routing, position=position, num_experts=4),
                        img_feat_dim=env.views.feature_dim)


@pytest.mark.parametrize("routing", ["text_mean_task", "max_cls"])
def test_a_routing_feature_declared_in_the_test_trains(toy_routings: None, world, routing: str) -> None:
    policy = build(world, routing, "query")
    feature = policy.local_branch.routing_feature
    assert isinstance(feature, RoutingFeature) and feature.parts == ROUTINGS[routing].parts
    assert (feature.merge is not None) == (len(feature.parts) > 1)  # W_m merges several parts only
    assert (feature.task_embedding is not None) == ROUTINGS[routing].task
    before = {n: p.detach().clone() for n, p in policy.named_parameters()}
    balance, grads = train_one_step(policy, world)
    assert balance > 0.0
    for branch in ("local_branch", "global_branch"):
        assert grads[f"{branch}.router.gate.weight"].abs().sum() > 0
        assert grads[f"{branch}.layers.0.cross_attn.attn.query.weight"].abs().sum() > 0  # the experts
        for name in (n for n in grads if n.startswith(f"{branch}.routing_feature.")):
            assert grads[name].abs().sum() > 0, name
    assert not torch.equal(before["local_branch.router.gate.weight"], policy.local_branch.router.gate.weight)


@pytest.mark.parametrize("routing", ["multi", "token"])
def test_an_out_position_declared_in_the_test_trains(out_position: None, world, routing: str) -> None:
    policy = build(world, routing, "out")
    attn = policy.global_branch.layers[0].cross_attn.attn
    assert isinstance(attn.out, MoELinear) and not isinstance(attn.query, MoELinear)
    assert policy.state_dict()["global_branch.layers.0.cross_attn.attn.out.weight"].shape == (4, 64, 64)
    assert {n for n, _ in expert_parameters(policy)} == {
        f"{b}_branch.layers.{i}.cross_attn.attn.out.{p}" for b in ("local", "global")
        for i in range(len(policy.local_branch.layers)) for p in ("weight", "bias")}
    balance, grads = train_one_step(policy, world)
    assert balance > 0.0
    routers = [n for n in grads if n.endswith(".router.gate.weight")]
    assert len(routers) == (2 if routing == "multi" else 2 * len(policy.local_branch.layers))
    assert all(grads[n].abs().sum() > 0 for n in routers)
    experts = grads["local_branch.layers.0.cross_attn.attn.out.weight"]
    assert (experts.flatten(1).abs().sum(1) > 0).sum() >= 2  # top-2 of 4: more than one expert was trained


def test_a_dense_checkpoint_upcycles_into_the_out_experts_and_keeps_the_function(out_position: None) -> None:
    torch.manual_seed(3)
    dense = build_policy("tiny").eval()
    torch.manual_seed(4)
    moe = build_policy("tiny", moe=MoEConfig(routing="multi", position="out", num_experts=4)).eval()
    report = load_checkpoint(moe, export_duet_state_dict(dense), source="duet")
    assert "local_branch.layers.0.cross_attn.attn.out.weight" in report.upcycled  # same key as the dense W_o
    assert all(".router." in k or ".routing_feature." in k for k in report.missing)
    batch = make_batch(batch=3)
    with torch.no_grad():
        a, _ = run_step(dense, batch)
        b, _ = run_step(moe, batch)
    torch.testing.assert_close(a.fused_logits, b.fused_logits, atol=1e-5, rtol=1e-4)


def test_declared_names_compose_through_the_config_overrides(toy_routings: None, out_position: None) -> None:
    cfg = compose_config("tiny", ["moe.routing=text_mean_task", "moe.position=out"])
    moe = MoEConfig.from_any(cfg.moe)
    assert moe.state_adaptive and moe.experts == ("out",)


def test_an_undeclared_position_fails_listing_the_declared_ones() -> None:
    with pytest.raises(ValueError, match="valid choices: query, kv, ffn"):
        MoEConfig(routing="multi", position="out")
