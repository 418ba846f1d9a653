"""Weights in and out: BERT init, DUET / ScaleVLN / SAME checkpoints by name, upcycling, shape errors, convert CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from duet_names import duet_shapes, fake_tensors, wrap, zero_stride_tensors
from model_helpers import make_batch, run_step

from samenav import convert
from samenav.models import (
    CheckpointShapeError,
    MoEConfig,
    SAMEPolicy,
    build_policy,
    export_duet_state_dict,
    load_bert_weights,
    load_checkpoint,
    load_policy,
    save_policy,
)
from samenav.models.config import load_model_config
from samenav.models.weights import convert_state_dict, resolve_text_init


def model_cfg(name: str, **overrides: object) -> dict:
    cfg = dict(load_model_config(name))
    cfg.update(overrides)
    return cfg


def tiny(moe: MoEConfig | None = None, seed: int = 0, **overrides: object) -> SAMEPolicy:
    torch.manual_seed(seed)
    return build_policy("tiny", moe=moe, **overrides)


# -- DUET / ScaleVLN checkpoints -----------------------------------------------------------------------------------
@pytest.mark.parametrize("ddp", [False, True])
def test_a_duet_checkpoint_maps_every_parameter_by_name(ddp: bool) -> None:
    source = fake_tensors(duet_shapes(model_cfg("tiny")))
    policy = tiny()
    report = load_checkpoint(policy, wrap(source, ddp=ddp), source="duet")
    assert report.unexpected == [] and report.missing == []
    assert len(report.mapped) == len(source) + 2 * 2  # the fused in_proj weight and bias each feed q, k and v
    sd = policy.state_dict()
    assert torch.equal(sd["text_layers.0.self_attn.attn.query.weight"],
                       source["lang_encoder.layer.0.attention.self.query.weight"])
    assert torch.equal(sd["text_embeddings.norm.weight"], source["embeddings.LayerNorm.weight"])
    q, k, v = source["img_embeddings.pano_encoder.layers.0.self_attn.in_proj_weight"].chunk(3)
    assert torch.equal(sd["pano_layers.0.attn.query.weight"], q)
    assert torch.equal(sd["pano_layers.0.attn.key.weight"], k)
    assert torch.equal(sd["pano_layers.0.attn.value.weight"], v)
    assert torch.equal(sd["global_branch.layers.0.cross_attn.attn.query.weight"],
                      source["global_encoder.encoder.x_layers.0.visual_attention.att.query.weight"])
    assert torch.equal(sd["local_branch.layers.0.ffn.fc2.weight"],
                      source["local_encoder.encoder.x_layers.0.visn_output.dense.weight"])
    assert torch.equal(sd["global_branch.graph_bias.weight"], source["global_encoder.sprel_linear.weight"])
    assert torch.equal(sd["obj_head.out.weight"], source["og_head.net.3.weight"])
    assert torch.equal(sd["fuse_head.hidden.weight"], source["sap_fuse_linear.net.0.weight"])


def test_the_duet_panorama_layer_computes_what_a_pre_norm_torch_encoder_layer_computes() -> None:
    torch.manual_seed(0)
    h = 64
    ref = torch.nn.TransformerEncoderLayer(h, 4, 128, dropout=0.0, activation="gelu", batch_first=True,
                                           norm_first=True).eval()
    source = fake_tensors(duet_shapes(model_cfg("tiny")))
    source |= {f"img_embeddings.pano_encoder.layers.0.{k}": v for k, v in ref.state_dict().items()}
    policy = tiny()
    load_checkpoint(policy, source, source="duet")
    x = torch.randn(3, 10, h)
    mask = torch.ones(3, 10, dtype=torch.bool)
    mask[1, 6:] = False
    ours = policy.pano_layers[0].eval()(x, mask)
    theirs = ref(x, src_key_padding_mask=~mask)
    torch.testing.assert_close(ours[mask], theirs[mask], atol=1e-5, rtol=1e-4)


def test_an_r2r_checkpoint_without_object_head_reports_it_missing_and_extras_unexpected() -> None:
    source = fake_tensors(duet_shapes(model_cfg("tiny"), with_objects=False))
    source["mlm_head.predictions.bias"] = torch.zeros(10)  # a pretraining head: not part of the policy
    report = load_checkpoint(tiny(), wrap(source, ddp=False), source="scalevln")
    assert sorted(report.missing) == sorted(f"obj_head.{m}.{p}" for m in ("hidden", "norm", "out")
                                            for p in ("weight", "bias"))
    assert report.unexpected == ["mlm_head.predictions.bias"]
    text = report.format()
    assert "obj_head.out.weight" in text and "mlm_head.predictions.bias" in text and "6 missing" in text


def test_a_checkpoint_that_does_not_fit_fails_naming_every_disagreeing_tensor_and_both_shapes() -> None:
    source = fake_tensors(duet_shapes(model_cfg("tiny")))  # 512-d image features
    with pytest.raises(CheckpointShapeError) as err:
        load_checkpoint(tiny(img_feat_dim=768), wrap(source, ddp=True), source="duet")
    msg = str(err.value)
    assert "img_embeddings.img_linear.weight [64, 512] -> pano_embeddings.img_linear.weight [64, 768]" in msg
    assert len(err.value.mismatches) == 1


def test_unknown_checkpoint_source_lists_the_choices() -> None:
    with pytest.raises(ValueError, match="duet, scalevln, same"):
        load_checkpoint(tiny(), {}, source="hamt")


# -- SAME checkpoints (per-expert tensors -> stacked experts) -------------------------------------------------------
@pytest.mark.parametrize(("routing", "position"), [("multi", "query"), ("multi_task", "kv"), ("text", "ffn"),
                                                   ("token", "ffn")])
def test_a_same_checkpoint_loads_every_expert_and_router(routing: str, position: str) -> None:
    moe = {"routing": routing, "position": position, "num_experts": 4}
    source = fake_tensors(duet_shapes(model_cfg("tiny"), moe=moe))
    policy = tiny(MoEConfig(routing=routing, position=position, num_experts=4))
    report = load_checkpoint(policy, wrap(source, ddp=True), source="same")
    assert report.unexpected == [] and report.missing == [] and report.upcycled == []
    sd = policy.state_dict()
    if position == "query":
        stack = sd["local_branch.layers.0.cross_attn.attn.query.weight"]
        for e in range(4):
            assert torch.equal(stack[e],
                               source[f"local_encoder.encoder.x_layers.0.visual_attention.att.query.experts.{e}.w.weight"])
    if position == "ffn":
        assert torch.equal(sd["global_branch.layers.0.ffn.norm.weight"][3],
                           source["global_encoder.encoder.x_layers.0.moe.experts.3.output.LayerNorm.weight"])
    if routing == "multi":
        assert torch.equal(sd["global_branch.routing_feature.merge.weight"],
                           source["global_encoder.encoder.routing_embed_merge.weight"])


def test_export_under_duet_names_and_load_back_is_the_identity() -> None:
    policy = tiny(MoEConfig(routing="multi_task", position="kv", num_experts=4), seed=1)
    exported = export_duet_state_dict(policy)
    assert set(exported) == set(duet_shapes(model_cfg("tiny"), moe={"routing": "multi_task", "position": "kv",
                                                                     "num_experts": 4}))
    other = tiny(MoEConfig(routing="multi_task", position="kv", num_experts=4), seed=2)
    load_checkpoint(other, exported, source="same")
    for (name, a), b in zip(policy.state_dict().items(), other.state_dict().values(), strict=True):
        assert torch.equal(a, b), name


# -- upcycling -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("position", ["query", "kv", "ffn"])
def test_upcycling_copies_the_dense_weight_into_every_expert_and_keeps_the_function(position: str) -> None:
    dense = tiny(seed=3).eval()
    moe = tiny(MoEConfig(routing="multi", position=position, num_experts=4), seed=4).eval()
    report = load_checkpoint(moe, export_duet_state_dict(dense), source="duet")
    assert report.unexpected == []
    assert all(".router." in k or ".routing_feature." in k for k in report.missing)  # only the routers start fresh
    assert report.upcycled, "the dense projections were copied into the expert stacks"
    for name in report.upcycled:
        stack = moe.state_dict()[name]
        assert all(torch.equal(stack[e], stack[0]) for e in range(4))
    batch = make_batch(batch=3)
    with torch.no_grad():
        a, _ = run_step(dense, batch)
        b, _ = run_step(moe, batch)
    torch.testing.assert_close(a.fused_logits, b.fused_logits, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(a.obj_logits, b.obj_logits, atol=1e-5, rtol=1e-4)


# -- BERT-format text encoder init ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_the_text_encoder_from_minilm_computes_what_hf_bert_computes() -> None:
    transformers = pytest.importorskip("transformers")
    path = resolve_text_init("minilm")
    config = transformers.BertConfig.from_pretrained(path.parent, num_hidden_layers=3)
    ref = transformers.BertModel.from_pretrained(path.parent, config=config, add_pooling_layer=False).eval()
    policy = build_policy("small").eval()  # conf/model/small.yaml: text_init minilm, 3 text layers
    ids = torch.tensor([[101, 2175, 2157, 1998, 3524, 102, 0, 0], [101, 2091, 1996, 5108, 102, 0, 0, 0]])
    mask = ids != 0
    from samenav.models import TextInputs

    with torch.no_grad():
        ours = policy.encode_text(TextInputs(ids=ids, mask=mask, task_ids=torch.zeros(2, dtype=torch.long)))
        theirs = ref(input_ids=ids, attention_mask=mask.long()).last_hidden_state
    torch.testing.assert_close(ours.embeds[mask], theirs[mask], atol=1e-4, rtol=1e-4)


def test_bert_weights_fill_the_text_encoder_and_report_the_rest() -> None:
    policy = build_policy("small", text_init=None)
    report = load_bert_weights(policy, "minilm")
    text_params = [k for k in policy.state_dict() if k.startswith(("text_embeddings.", "text_layers."))]
    assert report.missing == [] and len({d for _, d in report.mapped}) == len(text_params)
    assert "encoder.layer.5.output.dense.weight" in report.unexpected  # MiniLM has 6 layers, small uses 3
    assert "embeddings.position_ids" in report.unexpected


def test_bert_weights_that_do_not_fit_name_the_tensors() -> None:
    with pytest.raises(CheckpointShapeError, match=r"embeddings.word_embeddings.weight \[30522, 384\]"):
        load_bert_weights(tiny(), "minilm")  # tiny is 64 wide


def test_a_missing_checkpoint_file_fails_with_its_path(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope\.pt"):
        load_checkpoint(tiny(), tmp_path / "nope.pt")


# -- samenav checkpoints and the convert command -------------------------------------------------------------------
def test_save_and_load_policy_round_trip(tmp_path: Path) -> None:
    moe = {"routing": "multi", "position": "query", "num_experts": 4, "top_k": 2, "balance_coef": 0.8}
    policy = build_policy("tiny", moe=moe)
    save_policy(tmp_path / "p.pt", policy, model_cfg("tiny"), moe)
    again = load_policy(tmp_path / "p.pt")
    assert again.moe_config == policy.moe_config
    for (name, a), b in zip(policy.state_dict().items(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    report = load_checkpoint(build_policy("tiny", moe=moe), tmp_path / "p.pt")
    assert report.missing == [] and report.unexpected == []


@pytest.mark.parametrize("ddp", [False, True])
def test_convert_a_duet_checkpoint_file(tmp_path: Path, capsys: pytest.CaptureFixture[str], ddp: bool) -> None:
    source = fake_tensors(duet_shapes(model_cfg("tiny")))
    torch.save(wrap(source, ddp=ddp), tmp_path / "best_val_unseen")
    rc = convert.main([str(tmp_path / "best_val_unseen"), "--from", "duet", "model=tiny", f"out={tmp_path / 'p.pt'}"])
    out = capsys.readouterr().out
    assert rc == 0 and "0 missing, 0 unexpected" in out and "wrote" in out
    policy = load_policy(tmp_path / "p.pt")
    assert not policy.moe_config.enabled
    assert torch.equal(policy.state_dict()["obj_head.out.weight"], source["og_head.net.3.weight"])


def test_convert_a_same_checkpoint_keeps_its_experts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    moe = {"routing": "multi", "position": "query", "num_experts": 8}
    source = fake_tensors(duet_shapes(model_cfg("tiny"), moe=moe))
    torch.save(wrap(source, ddp=True), tmp_path / "same.pt")
    rc = convert.main([str(tmp_path / "same.pt"), "--from", "same", "model=tiny", f"out={tmp_path / 'p.pt'}"])
    assert rc == 0 and "0 missing, 0 unexpected" in capsys.readouterr().out
    policy = load_policy(tmp_path / "p.pt")
    assert policy.moe_config.routing == "multi" and policy.moe_config.num_experts == 8
    assert torch.equal(policy.state_dict()["global_branch.layers.0.cross_attn.attn.query.weight"][5],
                       source["global_encoder.encoder.x_layers.0.visual_attention.att.query.experts.5.w.weight"])


def test_convert_upcycles_a_dense_checkpoint_into_experts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    torch.save(wrap(fake_tensors(duet_shapes(model_cfg("tiny"))), ddp=False), tmp_path / "duet.pt")
    rc = convert.main([str(tmp_path / "duet.pt"), "--from", "scalevln", "model=tiny", "moe/routing=multi",
                       "moe/position=ffn", "moe.num_experts=4", f"out={tmp_path / 'p.pt'}"])
    out = capsys.readouterr().out
    assert rc == 0 and "upcycled" in out and "global_branch.router.gate.weight" in out  # the fresh router: missing
    assert load_policy(tmp_path / "p.pt").moe_config.position == "ffn"


def test_convert_reports_shape_mismatches_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                            ) -> None:
    torch.save(wrap(fake_tensors(duet_shapes(model_cfg("tiny"))), ddp=False), tmp_path / "duet.pt")
    rc = convert.main([str(tmp_path / "duet.pt"), "--from", "duet", "model=tiny", "model.img_feat_dim=768",
                       f"out={tmp_path / 'p.pt'}"])
    assert rc == 2 and not (tmp_path / "p.pt").exists()
    assert "img_embeddings.img_linear.weight [64, 512]" in capsys.readouterr().err


def test_convert_needs_an_output_and_a_known_model(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        convert.main([str(tmp_path / "x.pt"), "--from", "duet", "model=tiny"])
    with pytest.raises(SystemExit):
        convert.main([str(tmp_path / "x.pt"), "--from", "duet", "model=huge", f"out={tmp_path / 'p.pt'}"])


# -- paper size ----------------------------------------------------------------------------------------------------
def test_at_paper_size_every_duet_backbone_name_maps() -> None:
    shapes = duet_shapes(model_cfg("duet_base", obj_feat_dim=2048), with_objects=True)
    with torch.device("meta"):
        target = build_policy("duet_base", obj_feat_dim=2048).state_dict()
    converted, report = convert_state_dict(zero_stride_tensors(shapes), target, name="duet")
    assert report.unexpected == [] and report.missing == []
    assert set(converted) == set(target)
    assert sum(1 for k in shapes if k.startswith("lang_encoder.layer.")) == 9 * 16  # 9 BERT layers
    assert sum(1 for k in shapes if ".x_layers." in k) == 2 * 4 * 26  # 4 + 4 cross-modal layers of 26 tensors


@pytest.mark.slow
def test_convert_command_at_paper_size(tmp_path: Path) -> None:
    """The real entry point on a paper-size DUET checkpoint (init only, no forward)."""
    shapes = duet_shapes(model_cfg("duet_base", img_feat_dim=768))
    torch.save(wrap(zero_stride_tensors(shapes), ddp=True), tmp_path / "duet_r2r.pt")  # expanded: a few KB
    result = subprocess.run(
        [sys.executable, "-m", "samenav.convert", str(tmp_path / "duet_r2r.pt"), "--from", "duet", "model=duet_base",
         "model.img_feat_dim=768", f"out={tmp_path / 'p.pt'}"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "0 missing, 0 unexpected" in result.stdout
    assert (tmp_path / "p.pt").stat().st_size > 600e6  # 180M float32 parameters


# -- formats read off the file, sizes read off the tensors ---------------------------------------------------------
def test_the_format_is_read_from_the_file(tmp_path: Path) -> None:
    from samenav.models.weights import detect_format

    dense = fake_tensors(duet_shapes(model_cfg("tiny")))
    moe = {"routing": "multi", "position": "ffn", "num_experts": 4}
    assert detect_format(wrap(dense, ddp=True)) == "duet"
    assert detect_format(wrap(fake_tensors(duet_shapes(model_cfg("tiny"), moe=moe)), ddp=False)) == "same"
    policy = tiny()
    save_policy(tmp_path / "p.pt", policy, model_cfg("tiny"), None)
    assert detect_format(torch.load(tmp_path / "p.pt", weights_only=True)) == "samenav"
    lightning = {"pytorch-lightning_version": "2.6.0", "state_dict": {f"policy.{k}": v for k, v in
                                                                       policy.state_dict().items()}}
    assert detect_format(lightning) == "lightning"
    assert detect_format(policy.state_dict(), set(policy.state_dict())) == "samenav"
    with pytest.raises(ValueError, match="none of its 1 tensor names"):
        detect_format({"state_dict": {"encoder.foo.weight": torch.zeros(1)}})
    report = load_checkpoint(tiny(seed=5), lightning)  # source="auto"
    assert report.missing == [] and report.unexpected == []
    with pytest.raises(ValueError, match="is a lightning checkpoint, not duet"):
        load_checkpoint(tiny(), lightning, source="duet")


def test_the_sizes_are_read_off_a_checkpoints_tensors() -> None:
    from samenav.models.weights import infer_model_sizes

    cfg = model_cfg("tiny", img_feat_dim=768, obj_feat_dim=2048, vocab_size=1000, num_local_layers=3, ffn_size=96)
    sizes = {k: v for k, (v, _) in infer_model_sizes(fake_tensors(duet_shapes(cfg))).items()}
    assert sizes == {"model.vocab_size": 1000, "model.hidden_size": 64, "model.max_text_len": 512,
                     "model.type_vocab_size": 2, "model.img_feat_dim": 768, "model.obj_feat_dim": 2048,
                     "model.angle_feat_dim": 4, "model.max_action_steps": 100, "model.ffn_size": 96,
                     "model.num_text_layers": 1, "model.num_pano_layers": 1, "model.num_local_layers": 3,
                     "model.num_global_layers": 1}
    moe = {"routing": "multi", "position": "kv", "num_experts": 6}
    sizes = {k: v for k, (v, _) in infer_model_sizes(fake_tensors(duet_shapes(model_cfg("tiny"), moe=moe))).items()}
    assert sizes["moe.num_experts"] == 6 and sizes["moe.position"] == "kv"


def test_convert_takes_the_sizes_from_the_checkpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = model_cfg("tiny", img_feat_dim=768, vocab_size=1000, num_global_layers=2)
    source = fake_tensors(duet_shapes(cfg))
    torch.save(wrap(source, ddp=True), tmp_path / "duet.pt")
    assert convert.main([str(tmp_path / "duet.pt"), "model=tiny", f"out={tmp_path / 'p.pt'}"]) == 0  # --from auto
    out = capsys.readouterr().out
    for line in ("model.vocab_size=1000  (embeddings.word_embeddings.weight [1000, 64])",
                 "model.img_feat_dim=768  (img_embeddings.img_linear.weight [64, 768])",
                 "model.num_global_layers=2  (global_encoder.encoder.x_layers.N for N = 0..1)"):
        assert f"from the checkpoint's shapes: {line}" in out
    assert "0 missing, 0 unexpected" in out
    policy = load_policy(tmp_path / "p.pt")
    assert torch.equal(policy.state_dict()["global_branch.layers.1.ffn.fc1.weight"],
                       source["global_encoder.encoder.x_layers.1.visn_inter.dense.weight"])


def test_convert_reads_the_experts_of_a_same_checkpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    moe = {"routing": "multi_task", "position": "ffn", "num_experts": 3}
    torch.save(wrap(fake_tensors(duet_shapes(model_cfg("tiny"), moe=moe)), ddp=False), tmp_path / "same.pt")
    assert convert.main([str(tmp_path / "same.pt"), "model=tiny", f"out={tmp_path / 'p.pt'}"]) == 0
    assert "0 missing, 0 unexpected" in capsys.readouterr().out
    config = load_policy(tmp_path / "p.pt").moe_config
    assert (config.routing, config.position, config.num_experts) == ("multi_task", "ffn", 3)


def test_an_override_that_does_not_fit_names_the_one_that_would(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    torch.save(wrap(fake_tensors(duet_shapes(model_cfg("tiny", img_feat_dim=768))), ddp=False), tmp_path / "d.pt")
    rc = convert.main([str(tmp_path / "d.pt"), "model=tiny", "model.img_feat_dim=2048", f"out={tmp_path / 'p.pt'}"])
    err = capsys.readouterr().err.splitlines()
    assert rc == 2 and not (tmp_path / "p.pt").exists()
    assert err[1].strip().startswith("img_embeddings.img_linear.weight [64, 768] -> pano_embeddings.img_linear.weight")
    assert err[-1] == "overrides that fit this checkpoint: model.img_feat_dim=768"


def test_a_checkpoint_no_configuration_fits_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = fake_tensors(duet_shapes(model_cfg("tiny")))
    source["local_encoder.encoder.x_layers.0.visn_inter.dense.weight"] = torch.zeros(96, 64)  # FFN 96, not 128
    torch.save(wrap(source, ddp=False), tmp_path / "d.pt")
    rc = convert.main([str(tmp_path / "d.pt"), "model=tiny", f"out={tmp_path / 'p.pt'}"])
    err = capsys.readouterr().err.splitlines()
    assert rc == 2 and not (tmp_path / "p.pt").exists()
    assert "local_encoder.encoder.x_layers.0.visn_inter.dense.weight [96, 64]" in err[1]
    assert err[-1].startswith("no model.* override fits")


@pytest.mark.parametrize("content", [b"garbage, not a checkpoint", None])
def test_convert_a_garbage_file_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       content: bytes | None) -> None:
    src = tmp_path / "x.pt"
    if content is None:
        torch.save({"state_dict": {"foo.weight": torch.zeros(2)}}, src)  # a torch file, but nobody's policy
    else:
        src.write_bytes(content)
    rc = convert.main([str(src), "model=tiny", f"out={tmp_path / 'p.pt'}"])
    err = capsys.readouterr().err
    assert rc == 2 and not (tmp_path / "p.pt").exists()
    assert len(err.strip().splitlines()) == 1 and str(src) in err and err.startswith("error: ")


def test_the_convert_command_exits_2_on_a_garbage_file(tmp_path: Path) -> None:
    (tmp_path / "x.pt").write_text("hello")
    result = subprocess.run([sys.executable, "-m", "samenav.convert", str(tmp_path / "x.pt"), f"out={tmp_path}/p.pt"],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
