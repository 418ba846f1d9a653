# Test-sized model: random init, one layer of everything (the fast tests and the smoke profile).
_target_: samenav.models.policy.SAMEPolicy
hidden_size: 64
num_heads: 4
ffn_size: 128
num_text_layers: 1
num_pano_layers: 1
num_local_layers: 1
num_global_layers: 1
img_feat_dim: 512
obj_feat_dim: null
angle_feat_dim: 4
vocab_size: 30522
max_text_len: 512
type_vocab_size: 2
max_action_steps: 100
num_tasks: ${samenav.num_tasks:}   # rows of the task embedding (samenav.tasks)
dropout: 0.1
attn_dropout: 0.1
feat_dropout: 0.4
layer_norm_eps: 1.0e-12
text_init: null
ddp_safe: true
