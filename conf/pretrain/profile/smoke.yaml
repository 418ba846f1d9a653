# @package _global_
# Proves the whole pretraining path in seconds: the tiny world and model, a handful of steps.
defaults:
  - override /model: tiny
data:
  world_preset: tiny
  batch_size: 4
  val_batch_size: 8
  heldout_max_episodes: 4
trainer:
  max_steps: 4
  val_check_interval: 4
  log_every_n_steps: 1
callbacks:
  last:
    every_n_train_steps: 2
optim:
  lr: 1.0e-4
lr_schedule:
  name: constant
profile_name: smoke
