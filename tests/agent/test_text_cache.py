"""The rollout reuses one TextState for all steps of an episode, so dense text keys / values are projected once per
episode: the outputs and gradients must equal projecting them again at every step."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from samenav.models import build_policy
from samenav.models.synthetic import nav_inputs_from_panorama, random_panorama, random_text

MOES = [None, {"routing": "multi", "position": "query"}, {"routing": "token", "position": "kv"}]


def two_steps(policy, text_inputs, fresh_text: bool) -> tuple[torch.Tensor, torch.Tensor]:
    text = policy.encode_text(text_inputs)
    outs = []
    for seed in (1, 2):
        pano_in = random_panorama(4, img_dim=16, seed=seed)
        pano = policy.encode_panorama(pano_in)
        step_text = replace(text, cache={}) if fresh_text else text
        outs.append(policy.navigate(step_text, pano, nav_inputs_from_panorama(pano_in, pano, seed=seed)).fused_logits)
    return outs[0], outs[1]


@pytest.mark.parametrize("moe", MOES, ids=lambda m: "dense" if m is None else f"{m['routing']}/{m['position']}")
def test_cached_text_keys_values_change_nothing(moe):
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=16, moe=moe).eval()
    text_inputs = random_text(4, max_len=12)
    grads = []
    for fresh in (True, False):
        policy.zero_grad(set_to_none=True)
        a, b = two_steps(policy, text_inputs, fresh)
        loss = a.masked_fill(~torch.isfinite(a), 0).sum() + b.masked_fill(~torch.isfinite(b), 0).sum()
        loss.backward()
        grads.append({n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None})
        if fresh:
            reference = (a.detach(), b.detach())
        else:
            torch.testing.assert_close(a, reference[0])
            torch.testing.assert_close(b, reference[1])
    assert grads[0].keys() == grads[1].keys()
    for name in grads[0]:
        torch.testing.assert_close(grads[1][name], grads[0][name], msg=name)


def test_the_cache_holds_one_entry_per_dense_cross_attention():
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=16, num_local_layers=2, num_global_layers=3).eval()
    text = policy.encode_text(random_text(2, max_len=8))
    for seed in (1, 2, 3):
        pano_in = random_panorama(2, img_dim=16, seed=seed)
        pano = policy.encode_panorama(pano_in)
        policy.navigate(text, pano, nav_inputs_from_panorama(pano_in, pano, seed=seed))
    assert len(text.cache) == 5  # computed at the first step, reused at the next two
    kv_moe = build_policy("tiny", img_feat_dim=16, moe={"routing": "multi", "position": "kv"}).eval()
    text = kv_moe.encode_text(random_text(2, max_len=8))
    pano_in = random_panorama(2, img_dim=16, seed=1)
    pano = kv_moe.encode_panorama(pano_in)
    kv_moe.navigate(text, pano, nav_inputs_from_panorama(pano_in, pano, seed=1))
    assert text.cache == {}  # routed keys / values depend on the step's routing: never cached
