# Paper size: the DUET backbone of SAME (docs/model.md). Loads DUET / ScaleVLN / SAME checkpoints 1:1
# (python -m samenav.convert). The MoE part comes from the `moe` node: instantiate(cfg.model, moe=cfg.moe).
_target_: samenav.models.policy.SAMEPolicy
hidden_size: 768
num_heads: 12
ffn_size: 3072
num_text_layers: 9
num_pano_layers: 2
num_local_layers: 4
num_global_layers: 4
img_feat_dim: 512        # CLIP ViT-B/16 (SAME, ScaleVLN); 768 for DUET's ViT-B/16-ImageNet features
obj_feat_dim: null       # null = objects share the image projection (same extractor); else their dim
angle_feat_dim: 4
vocab_size: 30522        # bert-base-uncased ids
max_text_len: 512
type_vocab_size: 2
max_action_steps: 100
num_tasks: ${samenav.num_tasks:}   # rows of the task embedding: derived from the task registry (samenav.tasks)
dropout: 0.1
attn_dropout: 0.1
feat_dropout: 0.4
layer_norm_eps: 1.0e-12
text_init: null          # BERT-format weights for the text encoder; usually a converted ScaleVLN checkpoint instead
ddp_safe: true
