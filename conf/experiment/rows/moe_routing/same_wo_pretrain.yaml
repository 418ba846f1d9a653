# @package _global_
# Table 2 row 'same_wo_pretrain' (experiments/specs/moe_routing.yaml): SAME without any pretrained weights. The
# pretraining stage (MLM + SAP) is not implemented, so this differs from SAME only in what initialisation exists:
# no init_from checkpoint and a randomly initialised text encoder (instead of the profile's model.text_init).
init_from: null
model:
  text_init: null
