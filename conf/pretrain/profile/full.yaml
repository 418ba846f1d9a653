# @package _global_
# Paper size (ScaleVLN's DUET pretraining): 768-hidden backbone, batch 128, 200k steps, lr 5e-5 with 10k warmup
# steps, AdamW betas (0.9, 0.98), grad norm 5. Meant for GPUs: trainer=gpu or trainer=ddp.
defaults:
  - override /model: duet_base
data:
  world_preset: paper
  batch_size: 128
  val_batch_size: 128
  heldout_max_episodes: 512
trainer:
  max_steps: 200000
  val_check_interval: 10000
  log_every_n_steps: 1000
callbacks:
  last:
    every_n_train_steps: 2000
optim:
  lr: 5.0e-5
lr_schedule:
  name: linear
  warmup_steps: 10000
profile_name: full
