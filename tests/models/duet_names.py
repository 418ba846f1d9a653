"""Fake checkpoints with the parameter names and shapes that VLN-DUET / ScaleVLN / SAME actually save.

The names are written out here from those codebases' module trees (``GlocalTextPathNavCMT`` of DUET's
``vilmodel.py``: HF-style BERT layers, a DETR-style pre-norm panorama encoder built on ``nn.MultiheadAttention``,
``GraphLXRTXLayer`` cross-modal layers, ``ClsPrediction`` heads; SAME's ``TaskMoeBlock`` experts and routers),
independently of ``samenav.models.weights.DUET_RULES``, so the tests check the conversion table against them.
Tensors are zero-stride views (``expand``), so even a paper-size checkpoint costs no memory.
"""

from __future__ import annotations

from typing import Any

import torch

Shapes = dict[str, tuple[int, ...]]


def _linear(prefix: str, out_f: int, in_f: int) -> Shapes:
    return {f"{prefix}.weight": (out_f, in_f), f"{prefix}.bias": (out_f,)}


def _norm(prefix: str, h: int) -> Shapes:
    return {f"{prefix}.weight": (h,), f"{prefix}.bias": (h,)}


def _bert_layer(p: str, h: int, f: int) -> Shapes:
    s: Shapes = {}
    for name in ("query", "key", "value"):
        s |= _linear(f"{p}.attention.self.{name}", h, h)
    s |= _linear(f"{p}.attention.output.dense", h, h) | _norm(f"{p}.attention.output.LayerNorm", h)
    s |= _linear(f"{p}.intermediate.dense", f, h)
    s |= _linear(f"{p}.output.dense", h, f) | _norm(f"{p}.output.LayerNorm", h)
    return s


def _x_layer(p: str, h: int, f: int, moe: dict[str, Any] | None) -> Shapes:
    """``GraphLXRTXLayer``: visual_attention (BertXAttention), visn_self_att, visn_inter / visn_output."""
    s: Shapes = {}
    position = (moe or {}).get("position")
    e = (moe or {}).get("num_experts", 0)
    for name in ("query", "key", "value"):
        if (position == "query" and name == "query") or (position == "kv" and name != "query"):
            for i in range(e):
                s |= _linear(f"{p}.visual_attention.att.{name}.experts.{i}.w", h, h)
        else:
            s |= _linear(f"{p}.visual_attention.att.{name}", h, h)
    s |= _linear(f"{p}.visual_attention.output.dense", h, h) | _norm(f"{p}.visual_attention.output.LayerNorm", h)
    for name in ("query", "key", "value"):
        s |= _linear(f"{p}.visn_self_att.self.{name}", h, h)
    s |= _linear(f"{p}.visn_self_att.output.dense", h, h) | _norm(f"{p}.visn_self_att.output.LayerNorm", h)
    if position == "ffn":
        for i in range(e):
            q = f"{p}.moe.experts.{i}"
            s |= _linear(f"{q}.inter.dense", f, h) | _linear(f"{q}.output.dense", h, f)
            s |= _norm(f"{q}.output.LayerNorm", h)
        if moe and moe.get("routing") == "token":
            s[f"{p}.moe.gate.weight"] = (e, h)
    else:
        s |= _linear(f"{p}.visn_inter.dense", f, h)
        s |= _linear(f"{p}.visn_output.dense", h, f) | _norm(f"{p}.visn_output.LayerNorm", h)
    return s


def _cls_head(p: str, h: int, in_f: int | None = None) -> Shapes:
    return _linear(f"{p}.net.0", h, in_f or h) | _norm(f"{p}.net.2", h) | _linear(f"{p}.net.3", 1, h)


def duet_shapes(cfg: dict[str, Any], moe: dict[str, Any] | None = None, with_objects: bool = True) -> Shapes:
    """Names -> shapes of ``GlocalTextPathNavCMT.state_dict()`` for model config ``cfg`` (SAME names if ``moe``)."""
    h, f, a = cfg["hidden_size"], cfg["ffn_size"], cfg["angle_feat_dim"]
    s: Shapes = {
        "embeddings.word_embeddings.weight": (cfg["vocab_size"], h),
        "embeddings.position_embeddings.weight": (cfg["max_text_len"], h),
        "embeddings.token_type_embeddings.weight": (cfg["type_vocab_size"], h),
    }
    s |= _norm("embeddings.LayerNorm", h)
    for i in range(cfg["num_text_layers"]):
        s |= _bert_layer(f"lang_encoder.layer.{i}", h, f)
    s |= _linear("img_embeddings.img_linear", h, cfg["img_feat_dim"]) | _norm("img_embeddings.img_layer_norm", h)
    s |= _linear("img_embeddings.loc_linear", h, a + 3) | _norm("img_embeddings.loc_layer_norm", h)
    obj_dim = cfg.get("obj_feat_dim")
    if with_objects and obj_dim and obj_dim != cfg["img_feat_dim"]:
        s |= _linear("img_embeddings.obj_linear", h, obj_dim) | _norm("img_embeddings.obj_layer_norm", h)
    s["img_embeddings.nav_type_embedding.weight"] = (3, h)
    s |= _norm("img_embeddings.layer_norm", h)
    for i in range(cfg["num_pano_layers"]):
        p = f"img_embeddings.pano_encoder.layers.{i}"
        s |= {f"{p}.self_attn.in_proj_weight": (3 * h, h), f"{p}.self_attn.in_proj_bias": (3 * h,)}
        s |= _linear(f"{p}.self_attn.out_proj", h, h) | _linear(f"{p}.linear1", f, h) | _linear(f"{p}.linear2", h, f)
        s |= _norm(f"{p}.norm1", h) | _norm(f"{p}.norm2", h)
    s |= _norm("img_embeddings.pano_encoder.norm", h)
    s |= _linear("local_encoder.vp_pos_embeddings.0", h, 2 * a + 6) | _norm("local_encoder.vp_pos_embeddings.1", h)
    s |= _linear("global_encoder.gmap_pos_embeddings.0", h, a + 3) | _norm("global_encoder.gmap_pos_embeddings.1", h)
    s["global_encoder.gmap_step_embeddings.weight"] = (cfg["max_action_steps"], h)
    s |= _linear("global_encoder.sprel_linear", 1, 1)
    for branch, n in (("local", cfg["num_local_layers"]), ("global", cfg["num_global_layers"])):
        for i in range(n):
            s |= _x_layer(f"{branch}_encoder.encoder.x_layers.{i}", h, f, moe)
        if moe and moe.get("routing") not in (None, "none", "token"):
            p = f"{branch}_encoder.encoder"
            s[f"{p}.router.gate.weight"] = (moe["num_experts"], h)
            if moe["routing"].startswith("multi"):
                s |= _linear(f"{p}.routing_embed_merge", h, 2 * h)
            if moe["routing"].endswith("task"):
                s[f"{p}.task_embedding.weight"] = (cfg["num_tasks"], h)
    s |= _cls_head("global_sap_head", h) | _cls_head("local_sap_head", h) | _cls_head("sap_fuse_linear", h, 2 * h)
    if with_objects:
        s |= _cls_head("og_head", h)
    return s


def fake_tensors(shapes: Shapes, seed: int = 0) -> dict[str, torch.Tensor]:
    """Distinct random values per tensor (small models)."""
    g = torch.Generator().manual_seed(seed)
    return {k: torch.randn(v, generator=g) for k, v in shapes.items()}


def zero_stride_tensors(shapes: Shapes) -> dict[str, torch.Tensor]:
    """One scalar expanded to every shape: a paper-size checkpoint in a few bytes."""
    one = torch.ones(())
    return {k: one.expand(v) for k, v in shapes.items()}


def wrap(state_dict: dict[str, torch.Tensor], ddp: bool) -> dict[str, Any]:
    """What DUET's agent saves: ``{'vln_bert': {'epoch', 'state_dict': VLNBert.state_dict(), 'optimizer'}}``."""
    prefix = "module.vln_bert." if ddp else "vln_bert."
    return {"vln_bert": {"epoch": 3, "state_dict": {prefix + k: v for k, v in state_dict.items()}, "optimizer": {}}}
