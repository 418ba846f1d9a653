"""Config groups through Hydra, the way the trainer builds the policy: ``build_policy(cfg.model, cfg.moe)``."""

from __future__ import annotations

import itertools

import pytest
import torch
from hydra.errors import HydraException
from model_helpers import make_batch, run_step

from samenav.models import POSITIONS, ROUTINGS, SAMEPolicy
from samenav.models.config import build_policy, compose_config
from samenav.models.params import count_composed, count_parameters, main, table

MODELS = ("tiny", "small", "duet_base")
SIZES = {"tiny": 64, "small": 384, "duet_base": 768}


def test_the_config_groups_hold_every_routing_and_position() -> None:
    from samenav import CONF_DIR

    assert {p.stem for p in (CONF_DIR / "moe" / "routing").glob("*.yaml")} == set(ROUTINGS)
    assert {p.stem for p in (CONF_DIR / "moe" / "position").glob("*.yaml")} == set(POSITIONS)
    assert {p.stem for p in (CONF_DIR / "model").glob("*.yaml")} == set(MODELS)


def test_the_default_moe_is_same() -> None:
    cfg = compose_config("tiny")
    assert dict(cfg.moe) == {"routing": "multi", "position": "query", "num_experts": 8, "top_k": 2,
                             "balance_coef": 0.8, "balance_reduction": "mean"}


@pytest.mark.parametrize(("model", "routing", "position"), list(itertools.product(MODELS, ROUTINGS, POSITIONS)))
def test_every_model_routing_and_position_instantiates(model: str, routing: str, position: str) -> None:
    cfg = compose_config(model, [f"moe/routing={routing}", f"moe/position={position}", "moe.num_experts=4",
                                 "model.text_init=null"])
    with torch.device("meta"):
        policy = build_policy(cfg.model, cfg.moe)  # the trainer's call, DictConfig moe node included
    assert isinstance(policy, SAMEPolicy) and policy.hidden_size == SIZES[model]
    assert policy.moe_config.routing == routing and policy.moe_config.num_experts == 4
    count = count_parameters(policy)
    assert (count.experts > 0) == (routing != "none")
    if routing != "none":
        assert count.active < count.total


@pytest.mark.parametrize(("routing", "position"), list(itertools.product(ROUTINGS, POSITIONS)))
def test_every_tiny_combination_takes_a_training_step(routing: str, position: str) -> None:
    cfg = compose_config("tiny", [f"moe/routing={routing}", f"moe/position={position}"])
    torch.manual_seed(0)
    policy = build_policy(cfg.model, cfg.moe).train()
    out, _ = run_step(policy, make_batch(batch=2, num_objects=3))
    loss = out.fused_logits.where(out.fused_logits.isfinite(), 0.0).sum() + 0.8 * out.balance_loss
    loss = loss + out.obj_logits.where(out.obj_logits.isfinite(), 0.0).sum()  # type: ignore[union-attr]
    loss.backward()
    assert all(p.grad is not None for p in policy.parameters())


def test_unknown_routing_group_option_fails_listing_the_options() -> None:
    with pytest.raises(HydraException, match="multi_task"):
        compose_config("tiny", ["moe/routing=expert_choice"])


def test_an_unknown_routing_value_fails_at_instantiation_listing_the_choices() -> None:
    cfg = compose_config("tiny", ["moe.routing=expert_choice"])
    with pytest.raises(Exception, match="valid choices: none, token, task, text, text_task, multi, multi_task"):
        build_policy(cfg.model, cfg.moe)


# -- parameter counts ----------------------------------------------------------------------------------------------
def test_query_experts_add_fewer_parameters_than_kv_or_ffn_experts() -> None:
    rows = {(r["model"], r["position"]): r for r in table(models=("duet_base",))}
    added = {p: rows[("duet_base", p)]["added"] for p in POSITIONS}
    h, f, layers, e = 768, 3072, 8, 8
    router_and_merge = 2 * (e * h + 2 * h * h + h)  # one router + W_m per branch (multi routing)
    assert added["query"] == layers * (e - 1) * (h * h + h) + router_and_merge
    assert added["kv"] == layers * 2 * (e - 1) * (h * h + h) + router_and_merge
    assert added["ffn"] == layers * (e - 1) * (2 * h * f + f + h + 2 * h) + router_and_merge
    assert added["query"] < added["kv"] < added["ffn"]


def test_active_parameters_count_k_of_e_experts() -> None:
    _, moe, count, dense = count_composed(["model=tiny", "moe/position=ffn", "moe.num_experts=8", "moe.top_k=2"])
    assert moe.position == "ffn" and count.total > dense.total
    assert count.active == count.total - count.experts * 6 // 8


def test_params_command_prints_one_configuration(capsys: pytest.CaptureFixture[str]) -> None:
    main(["model=small", "moe/position=query"])
    out = capsys.readouterr().out
    assert "model=small routing=multi position=query experts=8 top_k=2" in out
    assert "total params" in out and "active per step" in out


def test_params_command_rejects_an_unknown_model() -> None:
    with pytest.raises(SystemExit):
        main(["model=huge"])
