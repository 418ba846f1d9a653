"""The policy computes DUET's function from DUET's weights: a recorded DUET rollout replayed call by call.

``tests/fixtures/duet_reference/`` (see its README) holds a small random-weight DUET checkpoint, every input DUET's
model received during one teacher-forced rollout of 4 episodes x 7 steps, and what it returned. The checkpoint goes
through ``samenav.convert``; a thin adapter (here, not in the model) reshapes DUET's batch dicts into our input
contracts; every output must match within 1e-5 on the positions the masks keep, with the same -inf positions.
The same holds for the model upcycled into experts (every expert a copy of the dense weight).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import torch
import torch.nn.functional as F
from torch import Tensor

from samenav import convert
from samenav.models import NavInputs, NavOutput, PanoramaInputs, SAMEPolicy, TextInputs, TextState, load_policy
from samenav.models.weights import read_checkpoint

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "duet_reference"
ATOL = 1e-5
# the overrides of conf/model/tiny.yaml that DUET's config.json spells out (num_x_layers 2, ViT features, vocab 1000)
DUET_OVERRIDES = ["model=tiny", "model.img_feat_dim=768", "model.vocab_size=1000", "model.num_local_layers=2",
                  "model.num_global_layers=2"]
MOE_OVERRIDES = {
    "query": ["moe/routing=multi", "moe/position=query", "moe.num_experts=4"],
    "ffn": ["moe/routing=multi", "moe/position=ffn", "moe.num_experts=4"],
}


@cache
def recorded() -> dict[str, Any]:
    return torch.load(FIXTURE / "steps.pt", weights_only=True)


def converted_policy(tmp_path: Path, extra: list[str], base: list[str] = DUET_OVERRIDES) -> SAMEPolicy:
    """``python -m samenav.convert duet_checkpoint.pt --from duet ...`` then ``load_policy``, in eval mode."""
    out = tmp_path / "policy.pt"
    rc = convert.main([str(FIXTURE / "duet_checkpoint.pt"), "--from", "duet", *base, *extra, f"out={out}"])
    assert rc == 0
    policy = load_policy(out).eval()
    return policy


# -- the adapter: DUET's batch dicts -> our contracts ------------------------------------------------------------
def text_inputs(language: Mapping[str, Tensor]) -> TextInputs:
    ids = language["txt_ids"]
    return TextInputs(ids=ids, mask=language["txt_masks"], task_ids=torch.zeros(len(ids), dtype=torch.long))


def panorama_inputs(batch: Mapping[str, Any]) -> PanoramaInputs:
    """DUET's ``loc_fts`` = [4 angle features; box 1, 1, 1] for views; ``nav_types`` 1 = candidate view."""
    loc = batch["loc_fts"]
    assert torch.equal(loc[..., 4:], torch.ones_like(loc[..., 4:])), "views carry the box feature [1, 1, 1]"
    views = batch["view_img_fts"].shape[1]
    view_mask = torch.arange(views)[None, :] < batch["view_lens"][:, None]
    return PanoramaInputs(view_feats=batch["view_img_fts"], view_angles=loc[..., :4], view_mask=view_mask,
                          cand_mask=batch["nav_types"] == 1)


def local_to_global(gmap_vpids: list[list[str]], vp_cand_vpids: list[list[str]], width: int) -> Tensor:
    """Map-node index of each local token: 0 for stop, the node of a candidate view, -1 elsewhere."""
    index = torch.full((len(gmap_vpids), width), -1, dtype=torch.long)
    for b, (nodes, cands) in enumerate(zip(gmap_vpids, vp_cand_vpids, strict=True)):
        index[b, 0] = 0
        for j, vp in enumerate(cands[1:], start=1):
            index[b, j] = nodes.index(vp)
    return index


def nav_inputs(batch: Mapping[str, Any]) -> tuple[TextState, NavInputs]:
    local = batch["vp_img_embeds"]
    text = TextState(embeds=batch["txt_embeds"], mask=batch["txt_masks"],
                     task_ids=torch.zeros(len(local), dtype=torch.long))
    nav = NavInputs(
        gmap_embeds=batch["gmap_img_embeds"],
        gmap_step_ids=batch["gmap_step_ids"],
        gmap_pos_fts=batch["gmap_pos_fts"],
        gmap_pair_dists=batch["gmap_pair_dists"],
        gmap_visited=batch["gmap_visited_masks"],
        gmap_mask=batch["gmap_masks"],
        local_embeds=local,
        local_pos_fts=batch["vp_pos_fts"],
        local_mask=batch["vp_masks"],
        local_nav_mask=batch["vp_nav_masks"],
        local_to_global=local_to_global(batch["gmap_vpids"], batch["vp_cand_vpids"], local.shape[1]),
        num_views=local.shape[1] - 1,
    )
    return text, nav


# -- replay --------------------------------------------------------------------------------------------------------
@dataclass
class Replayed:
    """Our outputs for one navigation step of the recording, beside DUET's."""

    step: dict[str, Any]
    pano_embeds: Tensor
    pano_mask: Tensor
    out: NavOutput
    gmap_embeds: Tensor
    vp_embeds: Tensor


def replay(policy: SAMEPolicy) -> Iterator[Replayed]:
    """Every recorded panorama and navigation call through ``policy`` (the branch outputs caught by a hook)."""
    branch_out: dict[str, Tensor] = {}
    hooks = [branch.register_forward_hook(lambda m, args, out, name=name: branch_out.__setitem__(name, out[0]))
             for name, branch in (("global", policy.global_branch), ("local", policy.local_branch))]
    try:
        with torch.no_grad():
            for step in recorded()["steps"]:
                pano = policy.encode_panorama(panorama_inputs(step["panorama_inputs"]))
                text, nav = nav_inputs(step["navigation_inputs"])
                out = policy.navigate(text, pano, nav)
                yield Replayed(step, pano.embeds, pano.mask, out, branch_out["global"], branch_out["local"])
    finally:
        for hook in hooks:
            hook.remove()


def assert_logits_match(ours: Tensor, duet: Tensor, what: str) -> None:
    """Same -inf positions, finite values within ``ATOL``."""
    assert torch.equal(torch.isinf(ours), torch.isinf(duet)), f"{what}: -inf positions differ"
    assert torch.equal(ours[torch.isinf(ours)], duet[torch.isinf(duet)]), f"{what}: signs of the infinities"
    finite = ~torch.isinf(duet)
    torch.testing.assert_close(ours[finite], duet[finite], atol=ATOL, rtol=0, msg=lambda m: f"{what}: {m}")


def check_policy(policy: SAMEPolicy) -> dict[str, int]:
    """Compare every output of every call; returns how many values were compared per output."""
    data = recorded()
    counts: dict[str, int] = {}

    def close(ours: Tensor, duet: Tensor, what: str) -> None:
        torch.testing.assert_close(ours, duet, atol=ATOL, rtol=0, msg=lambda m: f"{what}: {m}")
        counts[what.split("[")[0]] = counts.get(what.split("[")[0], 0) + duet.numel()

    language = data["language"]
    with torch.no_grad():
        text = policy.encode_text(text_inputs(language))
    mask = language["txt_masks"]
    close(text.embeds[mask], language["txt_embeds"][mask], "txt_embeds")

    for r in replay(policy):
        t = r.step["t"]
        duet_pano, duet_nav = r.step["panorama_outputs"], r.step["navigation_outputs"]
        nav_in = r.step["navigation_inputs"]
        assert torch.equal(r.pano_mask, duet_pano["pano_masks"])
        keep = duet_pano["pano_masks"]
        close(r.pano_embeds[keep], duet_pano["pano_embeds"][keep], f"pano_embeds[t={t}]")
        # the branch outputs on the rows the heads read (policy.readout: only those are computed)
        g_keep = nav_in["gmap_masks"] & ~nav_in["gmap_visited_masks"]
        g_keep[:, 0] = True
        close(r.gmap_embeds[g_keep], duet_nav["gmap_embeds"][g_keep], f"gmap_embeds[t={t}]")
        l_keep = nav_in["vp_nav_masks"]
        close(r.vp_embeds[l_keep], duet_nav["vp_embeds"][l_keep], f"vp_embeds[t={t}]")
        close(r.out.fuse_weight, r.step["fuse_weights"].squeeze(1), f"fuse_weight[t={t}]")
        for name in ("global_logits", "local_logits", "fused_logits"):
            assert_logits_match(getattr(r.out, name), duet_nav[name], f"{name}[t={t}]")
            counts[name] = counts.get(name, 0) + duet_nav[name].numel()
        assert r.out.obj_logits is None  # DUET's obj_logits was None: no objects in R2R
    return counts


# -- the tests -----------------------------------------------------------------------------------------------------
def test_the_fixture_is_what_its_config_says() -> None:
    """The recording's configuration is the one DUET_OVERRIDES builds (so a wrong override fails loudly here)."""
    config = json.loads((FIXTURE / "config.json").read_text())["model_config"]
    tensors = read_checkpoint(FIXTURE / "duet_checkpoint.pt")
    assert len(tensors) == 179 and sum(v.numel() for v in tensors.values()) == 440_645
    assert (config["hidden_size"], config["num_attention_heads"], config["intermediate_size"]) == (64, 4, 128)
    assert (config["vocab_size"], config["image_feat_size"], config["num_x_layers"]) == (1000, 768, 2)
    assert (config["num_l_layers"], config["num_pano_layers"], config["obj_feat_size"]) == (1, 1, 0)
    steps = recorded()["steps"]
    assert len(steps) == 7 and [s["t"] for s in steps] == list(range(7))


def test_the_converted_duet_checkpoint_maps_every_tensor(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    converted_policy(tmp_path, [])
    out = capsys.readouterr().out
    # 179 tensors; the fused panorama in_proj weight and bias each feed q, k and v: 2 x 2 more mappings
    assert "183 source tensors mapped onto 183 parameters" in out
    assert "0 unexpected" in out
    assert "6 missing" in out and "obj_head.out.weight" in out  # DUET builds no grounding head without objects


def test_sizes_read_off_the_checkpoint_give_duets_function(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """From the paper-size config, only the head count (invisible in the tensors) given: the converter reads every
    other size off the checkpoint, and the result computes DUET's function."""
    assert convert.main([str(FIXTURE / "duet_checkpoint.pt"), f"out={tmp_path / 'x.pt'}"]) == 2
    assert "set it" in capsys.readouterr().err  # 64 hidden, duet_base's 12 heads: names model.num_heads
    policy = converted_policy(tmp_path, [], base=["model=duet_base", "model.num_heads=4"])
    out = capsys.readouterr().out
    assert "from the checkpoint's shapes: model.img_feat_dim=768" in out and "model.num_local_layers=2" in out
    check_policy(policy)


def test_the_dense_policy_computes_duets_function(tmp_path: Path) -> None:
    counts = check_policy(converted_policy(tmp_path, []))
    assert counts["txt_embeds"] == (12 + 20 + 31 + 40) * 64
    assert counts["pano_embeds"] == 7 * 4 * 36 * 64
    assert counts["fuse_weight"] == 7 * 4
    assert counts["fused_logits"] == 4 * sum(s["navigation_inputs"]["gmap_masks"].shape[1] for s in recorded()["steps"])


@pytest.mark.parametrize("position", sorted(MOE_OVERRIDES))
def test_the_upcycled_moe_policy_computes_duets_function(tmp_path: Path, position: str) -> None:
    policy = converted_policy(tmp_path, MOE_OVERRIDES[position])
    assert policy.moe_config.enabled and policy.moe_config.position == position
    check_policy(policy)


def test_readout_of_every_token_gives_the_same_outputs(tmp_path: Path) -> None:
    """The difference on purpose: by default the last layers skip the rows no head reads (visited nodes, plain
    views), which come back as zeros where DUET has values (a sample that reads fewer rows than another in the batch
    computes some of them anyway, correctly). ``policy.readout = False`` computes every token, as DUET does; then
    the branch outputs match DUET's on every valid position too."""
    policy = converted_policy(tmp_path, [])
    zero_rows = 0
    for r in replay(policy):
        nav_in, duet_nav = r.step["navigation_inputs"], r.step["navigation_outputs"]
        for ours, duet in zip(r.gmap_embeds[nav_in["gmap_visited_masks"]],
                              duet_nav["gmap_embeds"][nav_in["gmap_visited_masks"]], strict=True):
            assert duet.abs().sum() > 0
            if ours.abs().sum() == 0:
                zero_rows += 1
            else:
                torch.testing.assert_close(ours, duet, atol=ATOL, rtol=0)
    assert zero_rows > 0
    policy.readout = False
    for r in replay(policy):
        nav_in, duet_nav = r.step["navigation_inputs"], r.step["navigation_outputs"]
        g_keep, l_keep = nav_in["gmap_masks"], nav_in["vp_masks"]
        torch.testing.assert_close(r.gmap_embeds[g_keep], duet_nav["gmap_embeds"][g_keep], atol=ATOL, rtol=0)
        torch.testing.assert_close(r.vp_embeds[l_keep], duet_nav["vp_embeds"][l_keep], atol=ATOL, rtol=0)
        assert_logits_match(r.out.fused_logits, duet_nav["fused_logits"], f"fused_logits[t={r.step['t']}]")


def test_the_imitation_loss_is_duets(tmp_path: Path) -> None:
    """DUET's ``ml_loss``: sum over steps of CE(fused logits, teacher target, ignore -100, summed) / batch size."""
    policy = converted_policy(tmp_path, [])
    data = recorded()
    total = sum(F.cross_entropy(r.out.fused_logits, r.step["teacher_targets"], ignore_index=-100, reduction="sum")
                for r in replay(policy))
    batch = len(data["episodes"])
    torch.testing.assert_close(total / batch, data["ml_loss"], atol=ATOL, rtol=0)
    assert float(data["ml_loss"]) > 1.0  # a real loss, not the trivial 0 of a one-node map


def test_a_wrong_weight_is_caught(tmp_path: Path) -> None:
    """The comparison can fail: a perturbed graph-distance weight changes the global logits beyond the tolerance."""
    policy = converted_policy(tmp_path, [])
    with torch.no_grad():
        policy.global_branch.graph_bias.weight.add_(0.01)
    with pytest.raises(AssertionError, match="gmap_embeds"):
        check_policy(policy)
