"""One policy builder: a preset name, the trainer's composed nodes and a checkpoint's plain mappings build the same
policy, and an impossible value is the constructor's own one-line error."""

from __future__ import annotations

import pytest
import torch

from samenav.models import MoEConfig, build_policy
from samenav.models.config import compose_config, load_model_config
from samenav.models.weights import load_policy, save_policy


def _seeded(*args: object, **kwargs: object) -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    return build_policy(*args, **kwargs).state_dict()  # type: ignore[arg-type]


def _same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_name_a_composed_node_and_a_plain_mapping_build_the_same_policy() -> None:
    cfg = compose_config("tiny", ["moe.num_experts=4"])
    moe = {"routing": "multi", "position": "query", "num_experts": 4, "top_k": 2, "balance_coef": 0.8}
    by_name = _seeded("tiny", moe=MoEConfig(**moe))
    assert _same(by_name, _seeded(cfg.model, cfg.moe))  # the trainer's DictConfig nodes
    assert _same(by_name, _seeded(dict(load_model_config("tiny")), moe))  # a checkpoint's plain config
    assert by_name["local_branch.router.gate.weight"].shape[0] == 4  # the MoE node reached the policy


def test_keyword_overrides_replace_model_keys() -> None:
    state = build_policy("tiny", img_feat_dim=16, num_local_layers=1).state_dict()
    assert state["pano_embeddings.img_linear.weight"].shape == (64, 16)
    assert {k.split(".")[2] for k in state if k.startswith("local_branch.layers.")} == {"0"}


def test_the_constructor_error_is_raised_as_is_not_wrapped_by_hydra() -> None:
    with pytest.raises(ValueError, match=r"need 1 <= top_k <= num_experts, got top_k=3, num_experts=2"):
        build_policy("tiny", moe={"routing": "multi", "position": "query", "num_experts": 2, "top_k": 3})


def test_bad_model_configs_are_named() -> None:
    with pytest.raises(ValueError, match=r"unknown model config 'huge'; valid choices: duet_base, small, tiny"):
        build_policy("huge")
    with pytest.raises(ValueError, match=r"model config needs a _target_"):
        build_policy({"hidden_size": 64})


def test_a_saved_policy_file_rebuilds_through_the_same_builder(tmp_path) -> None:
    torch.manual_seed(0)
    policy = build_policy("tiny", text_init=None)
    cfg = dict(load_model_config("tiny"))
    save_policy(tmp_path / "p.pt", policy, cfg, None)
    assert _same(policy.state_dict(), load_policy(tmp_path / "p.pt").state_dict())
