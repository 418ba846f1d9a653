"""SAMEPolicy behaviour: per-sample independence, padding invariance, routing granularity, fusion, grounding, DDP."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields, replace

import pytest
import torch
from model_helpers import make_batch, run_step

from samenav.models import MoELinear, NavInputs, NavOutput, PanoramaInputs, Router, SAMEPolicy, TextInputs
from samenav.models.moe import MoEFFN
from samenav.models.policy import dynamic_fusion
from samenav.models.synthetic import nav_inputs_from_panorama

Build = Callable[..., SAMEPolicy]
CASES = [(r, "query") for r in ("none", "token", "task", "text", "text_task", "multi", "multi_task")] + [
    ("multi", "kv"), ("multi", "ffn"), ("token", "kv"), ("token", "ffn"),
]


def _slice(obj: object, i: int) -> object:
    """Sample ``i`` of a TextInputs / PanoramaInputs / NavInputs (tensors sliced, ints kept)."""
    values = {f.name: getattr(obj, f.name) for f in fields(obj)}  # type: ignore[arg-type]
    return replace(obj, **{k: v[i : i + 1] for k, v in values.items() if isinstance(v, torch.Tensor)})  # type: ignore[type-var]


def _garbage_pad(x: torch.Tensor, extra: int, dim: int, g: torch.Generator, fill: object = None) -> torch.Tensor:
    shape = list(x.shape)
    shape[dim] = extra
    if fill is not None:
        pad = torch.full(shape, fill, dtype=x.dtype)
    elif x.dtype == torch.bool:
        pad = torch.randint(0, 2, shape, generator=g).bool()
    elif x.dtype == torch.long:
        pad = torch.randint(1, 50, shape, generator=g)
    else:
        pad = 100 * torch.randn(shape, generator=g)
    return torch.cat([x, pad], dim=dim)


def navigate(policy: SAMEPolicy, text_in: TextInputs, pano_in: PanoramaInputs, nav: NavInputs,
             pad: int = 0, seed: int = 0) -> NavOutput:
    """Run one step; with ``pad`` > 0, append ``pad`` masked garbage text tokens, objects and map nodes."""
    g = torch.Generator().manual_seed(seed)
    if pad:
        text_in = replace(text_in, ids=_garbage_pad(text_in.ids, pad, 1, g),
                          mask=_garbage_pad(text_in.mask, pad, 1, g, False))
        assert pano_in.obj_feats is not None and pano_in.obj_angles is not None
        assert pano_in.obj_boxes is not None and pano_in.obj_mask is not None
        pano_in = replace(pano_in, obj_feats=_garbage_pad(pano_in.obj_feats, pad, 1, g),
                          obj_angles=_garbage_pad(pano_in.obj_angles, pad, 1, g),
                          obj_boxes=_garbage_pad(pano_in.obj_boxes, pad, 1, g),
                          obj_mask=_garbage_pad(pano_in.obj_mask, pad, 1, g, False))
    text = policy.encode_text(text_in)
    pano = policy.encode_panorama(pano_in)
    if pad:
        n = nav.gmap_mask.shape[1]
        dists = _garbage_pad(_garbage_pad(nav.gmap_pair_dists, pad, 1, g), pad, 2, g)
        dists[:, :n, :n] = nav.gmap_pair_dists
        nav = replace(
            nav,
            gmap_embeds=_garbage_pad(nav.gmap_embeds, pad, 1, g),
            gmap_step_ids=_garbage_pad(nav.gmap_step_ids, pad, 1, g),
            gmap_pos_fts=_garbage_pad(nav.gmap_pos_fts, pad, 1, g),
            gmap_pair_dists=dists,
            gmap_visited=_garbage_pad(nav.gmap_visited, pad, 1, g),
            gmap_mask=_garbage_pad(nav.gmap_mask, pad, 1, g, False),
            local_embeds=torch.cat([pano.embeds.new_zeros(pano.embeds.shape[0], 1, pano.embeds.shape[2]),
                                    pano.embeds], dim=1),
            local_pos_fts=_garbage_pad(nav.local_pos_fts, pad, 1, g),
            local_mask=_garbage_pad(nav.local_mask, pad, 1, g, False),
            local_nav_mask=_garbage_pad(nav.local_nav_mask, pad, 1, g, False),
            local_to_global=_garbage_pad(nav.local_to_global, pad, 1, g, -1),
        )
    return policy.navigate(text, pano, nav)


def assert_same_decision(a: NavOutput, b: NavOutput, nodes: int, objects: int) -> None:
    """``a`` and ``b`` (one sample each) agree on the real nodes / objects and on every routing decision."""
    torch.testing.assert_close(a.fused_logits[:, :nodes], b.fused_logits[:, :nodes], atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(a.fuse_weight, b.fuse_weight, atol=1e-5, rtol=1e-4)
    assert a.obj_logits is not None and b.obj_logits is not None
    torch.testing.assert_close(a.obj_logits[:, :objects], b.obj_logits[:, :objects], atol=1e-5, rtol=1e-4)
    assert a.routing.keys() == b.routing.keys()
    for name, ra in a.routing.items():
        rb = b.routing[name]
        if ra.mask is None:  # one decision per sample
            assert torch.equal(ra.topk_idx, rb.topk_idx), name
            torch.testing.assert_close(ra.probs, rb.probs, atol=1e-5, rtol=1e-4)
        else:  # token routing: compare the real tokens, in order
            assert torch.equal(ra.topk_idx[ra.mask], rb.topk_idx[rb.mask]), name


@pytest.mark.parametrize(("routing", "position"), CASES)
def test_a_samples_decision_and_routing_do_not_depend_on_the_rest_of_the_batch(
    tiny_policy: Build, routing: str, position: str
) -> None:
    policy = tiny_policy(routing, position).eval()
    batch = make_batch(batch=4)
    with torch.no_grad():
        text = policy.encode_text(batch.text)
        pano = policy.encode_panorama(batch.pano)
        nav = nav_inputs_from_panorama(batch.pano, pano, num_nodes=8, seed=2)
        full = policy.navigate(text, pano, nav)
        for i in range(4):
            alone = navigate(policy, _slice(batch.text, i), _slice(batch.pano, i), _slice(nav, i))  # type: ignore[arg-type]
            one = NavOutput(
                global_logits=full.global_logits[i : i + 1], local_logits=full.local_logits[i : i + 1],
                fused_logits=full.fused_logits[i : i + 1], fuse_weight=full.fuse_weight[i : i + 1],
                obj_logits=None if full.obj_logits is None else full.obj_logits[i : i + 1],
                balance_loss=full.balance_loss,
                routing={k: _row_slice(v, i, 4) for k, v in full.routing.items()},
            )
            assert_same_decision(one, alone, nodes=8, objects=5)


def _row_slice(info, i: int, batch: int):  # type: ignore[no-untyped-def]
    rows = info.topk_idx.shape[0] // batch
    sl = slice(i * rows, (i + 1) * rows)
    return replace(info, probs=info.probs[sl], topk_idx=info.topk_idx[sl], topk_weight=info.topk_weight[sl],
                   mask=None if info.mask is None else info.mask[sl])


@pytest.mark.parametrize(("routing", "position"), CASES)
def test_padding_with_garbage_changes_neither_scores_nor_routing(tiny_policy: Build, routing: str,
                                                                 position: str) -> None:
    policy = tiny_policy(routing, position).eval()
    batch = make_batch(batch=2)
    with torch.no_grad():
        pano = policy.encode_panorama(batch.pano)
        nav = nav_inputs_from_panorama(batch.pano, pano, num_nodes=8, seed=2)
        plain = navigate(policy, batch.text, batch.pano, nav)
        padded = navigate(policy, batch.text, batch.pano, nav, pad=6)
    for i in range(2):
        a = NavOutput(plain.global_logits[i:i + 1], plain.local_logits[i:i + 1], plain.fused_logits[i:i + 1],
                      plain.fuse_weight[i:i + 1], plain.obj_logits[i:i + 1], plain.balance_loss,  # type: ignore[index]
                      {k: _row_slice(v, i, 2) for k, v in plain.routing.items()})
        b = NavOutput(padded.global_logits[i:i + 1], padded.local_logits[i:i + 1], padded.fused_logits[i:i + 1],
                      padded.fuse_weight[i:i + 1], padded.obj_logits[i:i + 1], padded.balance_loss,  # type: ignore[index]
                      {k: _row_slice(v, i, 2) for k, v in padded.routing.items()})
        assert_same_decision(a, b, nodes=8, objects=5)
    assert padded.fused_logits[:, 8:].isneginf().all(), "padded map nodes can never be chosen"
    assert padded.obj_logits is not None and padded.obj_logits[:, 5:].isneginf().all()


# -- routing granularity -------------------------------------------------------------------------------------------
def _record_routes(policy: SAMEPolicy) -> dict[str, list[object]]:
    """Forward hooks: which routing decision each MoE module received, and how often each router ran."""
    seen: dict[str, list[object]] = {}
    for name, module in policy.named_modules():
        if isinstance(module, MoELinear | MoEFFN) and not name.endswith((".fc1", ".fc2")):
            module.register_forward_hook(lambda m, args, out, n=name: seen.setdefault(n, []).append(args[1]))
        if isinstance(module, Router):
            module.register_forward_hook(lambda m, args, out, n=name: seen.setdefault(n, []).append(out))
    return seen


@pytest.mark.parametrize("position", ["query", "kv", "ffn"])
def test_state_adaptive_routing_decides_once_per_step_per_branch_for_all_its_layers(
    tiny_policy: Build, position: str
) -> None:
    policy = SAMEPolicy(**{**_tiny_sizes(), "num_local_layers": 2, "num_global_layers": 3},
                        moe={"routing": "multi", "position": position})
    seen = _record_routes(policy)
    out, _ = run_step(policy.eval(), make_batch(batch=3))
    assert set(out.routing) == {"global", "local"}
    for branch, layers in (("global", 3), ("local", 2)):
        assert len(seen[f"{branch}_branch.router"]) == 1  # one decision this step
        decision = seen[f"{branch}_branch.router"][0]
        users = [v for k, v in seen.items() if k.startswith(f"{branch}_branch.layers.")]
        per_layer = 2 if position == "kv" else 1
        assert len(users) == layers * per_layer
        assert all(calls == [decision] for calls in users)  # every layer reuses the very same decision
        assert out.routing[branch].topk_idx.shape == (3, 2)


def test_token_routing_decides_per_token_in_every_layer(tiny_policy: Build) -> None:
    policy = SAMEPolicy(**{**_tiny_sizes(), "num_local_layers": 2, "num_global_layers": 2},
                        moe={"routing": "token", "position": "query"})
    out, nav = run_step(policy.eval(), make_batch(batch=3))
    assert set(out.routing) == {"global.0", "global.1", "local.0", "local.1"}
    assert out.routing["global.0"].topk_idx.shape == (3 * nav.gmap_mask.shape[1], 2)
    assert torch.equal(out.routing["local.1"].mask, nav.local_mask.reshape(-1))
    assert not torch.equal(out.routing["local.0"].topk_idx, out.routing["local.1"].topk_idx)


def _tiny_sizes() -> dict[str, object]:
    return dict(hidden_size=32, num_heads=4, ffn_size=64, num_text_layers=1, num_pano_layers=1, dropout=0.0,
                attn_dropout=0.0, feat_dropout=0.0)


def test_dense_policy_has_no_routing_and_zero_balance_loss(tiny_policy: Build) -> None:
    out, _ = run_step(tiny_policy("none").eval(), make_batch())
    assert out.routing == {} and out.balance_loss.item() == 0.0


@pytest.mark.parametrize(("routing", "routers"), [("multi", 2), ("token", 4)])
def test_balance_loss_is_the_mean_over_the_routers_of_the_step(routing: str, routers: int) -> None:
    from samenav.models import MoEConfig, balance_loss, build_policy

    torch.manual_seed(0)
    policy = build_policy("tiny", moe=MoEConfig(routing=routing), num_local_layers=2, num_global_layers=2)
    out, _ = run_step(policy.eval(), make_batch())
    assert len(out.routing) == routers  # state-adaptive: one per branch; token: one per layer and branch (2 x 2)
    expected = torch.stack([balance_loss(info) for info in out.routing.values()]).mean()
    assert torch.allclose(out.balance_loss, expected)


# -- outputs -------------------------------------------------------------------------------------------------------
def test_step_outputs_follow_the_contract(tiny_policy: Build) -> None:
    out, nav = run_step(tiny_policy("multi").eval(), make_batch(batch=4, num_objects=5))
    b, n = nav.gmap_mask.shape
    assert out.fused_logits.shape == out.global_logits.shape == (b, n)
    assert out.local_logits.shape == nav.local_mask.shape
    assert ((out.fuse_weight > 0) & (out.fuse_weight < 1)).all()
    assert out.global_logits[nav.gmap_visited].isneginf().all(), "visited nodes are masked out of the global scores"
    assert out.local_logits[~nav.local_nav_mask].isneginf().all()
    assert out.fused_logits[:, 0].isfinite().all(), "stop is always possible"


def test_object_grounding_scores_the_objects_from_the_instruction(tiny_policy: Build) -> None:
    policy = tiny_policy("multi").eval()
    batch = make_batch(batch=2, num_objects=5)
    out, _ = run_step(policy, batch)
    assert out.obj_logits is not None and out.obj_logits.shape == (2, 5)
    assert out.obj_logits[~batch.pano.obj_mask].isneginf().all()
    assert out.obj_logits[batch.pano.obj_mask].isfinite().all()
    other_text = replace(batch.text, ids=batch.text.ids.flip(0), mask=batch.text.mask.flip(0))
    out2, _ = run_step(policy, replace(batch, text=other_text))
    assert not torch.allclose(out.obj_logits[batch.pano.obj_mask], out2.obj_logits[batch.pano.obj_mask])


def test_grounding_loss_trains_the_object_head(tiny_policy: Build) -> None:
    policy = tiny_policy("multi").train()
    batch = make_batch(batch=2, num_objects=5)
    batch.pano.obj_mask[:] = True  # five candidates each, so the cross-entropy is not saturated
    out, _ = run_step(policy, batch)
    assert out.obj_logits is not None
    torch.nn.functional.cross_entropy(out.obj_logits, torch.tensor([0, 0])).backward()
    assert policy.obj_head.out.weight.grad is not None and policy.obj_head.out.weight.grad.abs().sum() > 0


def test_tasks_without_objects_have_no_grounding_scores(tiny_policy: Build) -> None:
    out, nav = run_step(tiny_policy("multi").eval(), make_batch(num_objects=0))
    assert out.obj_logits is None and nav.local_mask.shape[1] == 1 + 36


@pytest.mark.parametrize(("routing", "position"), [("none", "query"), ("multi", "query"), ("multi", "ffn"),
                                                   ("token", "query"), ("token", "kv"), ("token", "ffn")])
def test_the_last_layer_computes_only_what_the_heads_read_and_nothing_changes(
    routing: str, position: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import samenav.models.policy as policy_module

    policy = SAMEPolicy(**{**_tiny_sizes(), "num_local_layers": 2, "num_global_layers": 2},
                        moe={"routing": routing, "position": position}).eval()
    batch = make_batch(batch=3, num_objects=5)
    readouts: list[tuple[int, int]] = []

    def step() -> tuple[NavOutput, dict[str, torch.Tensor]]:
        policy.zero_grad(set_to_none=True)
        out, _ = run_step(policy, batch)
        loss = sum(t.where(t.isfinite(), 0.0).square().sum() for t in (out.fused_logits, out.obj_logits))
        (loss + out.fuse_weight.sum() + out.balance_loss).backward()  # type: ignore[union-attr]
        return out, {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}

    readout_index = policy_module.readout_index

    def recording(read: torch.Tensor, size: int | None = None) -> torch.Tensor:
        index = readout_index(read, size)
        readouts.append((index.shape[1], read.shape[1]))
        return index

    monkeypatch.setattr(policy_module, "readout_index", recording)
    pruned, pruned_grads = step()
    if routing == "token" and position == "ffn":
        assert readouts == [], "token routing at the FFN routes every token's output: nothing may be skipped"
    else:
        assert len(readouts) == 2 and all(r < length for r, length in readouts), "both branches skip tokens"
    # the reference: the last layers compute every token
    policy.readout = False
    full, full_grads = step()
    assert len(readouts) == (0 if routing == "token" and position == "ffn" else 2), "the reference skips nothing"

    for name in ("global_logits", "local_logits", "fused_logits", "fuse_weight", "obj_logits"):
        torch.testing.assert_close(getattr(pruned, name), getattr(full, name), atol=1e-5, rtol=1e-4, msg=name)
    torch.testing.assert_close(pruned.balance_loss, full.balance_loss)
    assert pruned_grads.keys() == full_grads.keys()
    for name, grad in full_grads.items():
        torch.testing.assert_close(pruned_grads[name], grad, atol=1e-5, rtol=1e-4, msg=name)


# -- dynamic fusion (hand-made) ------------------------------------------------------------------------------------
def test_dynamic_fusion_adds_neighbours_and_sends_backtracking_mass_to_far_nodes() -> None:
    # map: 0 stop, 1 current (visited), 2 visited neighbour, 3 unvisited neighbour, 4 unvisited far node, 5 padding
    g = torch.tensor([[1.0, 9.0, 9.0, 2.0, 3.0, 7.0]])
    local = torch.tensor([[0.5, 1.0, 4.0, 8.0]])  # stop, a non-navigable view, view -> node 2, view -> node 3
    visited = torch.tensor([[False, True, True, False, False, False]])
    mask = torch.tensor([[True, True, True, True, True, False]])
    nav_mask = torch.tensor([[True, False, True, True]])
    to_global = torch.tensor([[0, -1, 2, 3]])
    w = torch.tensor([0.25])
    gl, ll, fused = dynamic_fusion(g, local, w, visited, mask, nav_mask, to_global)
    inf = float("-inf")
    assert torch.equal(gl, torch.tensor([[0.25, inf, inf, 0.5, 0.75, inf]]))
    assert torch.equal(ll, torch.tensor([[0.375, inf, 3.0, 6.0]]))
    # stop: 0.25 + 0.375; node 3 (neighbour): 0.5 + 6; node 4 (reached by backtracking via node 2): 0.75 + 3
    assert torch.equal(fused, torch.tensor([[0.625, inf, inf, 6.5, 3.75, inf]]))


# -- DDP safety ----------------------------------------------------------------------------------------------------
def _params_without_grad(policy: SAMEPolicy, num_objects: int, obj_dim: int = 48) -> set[str]:
    policy.train()
    policy.zero_grad(set_to_none=True)
    out, _ = run_step(policy, make_batch(batch=3, num_objects=num_objects, obj_dim=obj_dim))
    loss = out.fused_logits.where(out.fused_logits.isfinite(), 0.0).sum() + out.balance_loss
    if out.obj_logits is not None:
        loss = loss + out.obj_logits.where(out.obj_logits.isfinite(), 0.0).sum()
    loss.backward()
    return {n for n, p in policy.named_parameters() if p.grad is None}


@pytest.mark.parametrize(("routing", "position"), [("multi", "query"), ("multi_task", "kv"), ("token", "ffn"),
                                                   ("task", "ffn"), ("none", "query")])
def test_ddp_safe_every_parameter_gets_a_gradient_every_step(routing: str, position: str) -> None:
    # 16 experts for 3 samples: most experts are chosen by nobody, yet their stacks get (zero) gradients;
    # objects have their own projection (obj_feat_dim 48), unused on an R2R-like step without objects
    policy = SAMEPolicy(**_tiny_sizes(), obj_feat_dim=48,
                        moe={"routing": routing, "position": position, "num_experts": 16})
    assert _params_without_grad(policy, num_objects=0) == set()
    assert _params_without_grad(policy, num_objects=5) == set()


def test_without_ddp_safe_the_unused_parameters_are_exactly_the_object_modules() -> None:
    policy = SAMEPolicy(**_tiny_sizes(), obj_feat_dim=48, ddp_safe=False, moe={"routing": "multi"})
    unused = _params_without_grad(policy, num_objects=0)  # an R2R-like step: no objects
    assert unused == {"obj_head.hidden.weight", "obj_head.hidden.bias", "obj_head.norm.weight", "obj_head.norm.bias",
                      "obj_head.out.weight", "obj_head.out.bias", "pano_embeddings.obj_linear.weight",
                      "pano_embeddings.obj_linear.bias", "pano_embeddings.obj_norm.weight",
                      "pano_embeddings.obj_norm.bias"}
    # the expert stacks themselves never go unused: unchosen experts get zero gradients, not None
    safe = SAMEPolicy(**_tiny_sizes(), obj_feat_dim=48, ddp_safe=True, moe={"routing": "multi"})
    assert _params_without_grad(safe, num_objects=0) == set()
