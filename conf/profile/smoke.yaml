# @package _global_
# Proves the whole path in CI time: the tiny world, the tiny model, a handful of steps (well under a minute).
defaults:
  - override /model: tiny
data:
  world_preset: tiny
  batch_size: 4
  val_batch_size: 16
  val_max_episodes: 8
trainer:
  max_steps: 6
  val_check_interval: 3
  log_every_n_steps: 1
callbacks:
  last:
    every_n_train_steps: 3
optim:
  lr: 1.0e-4
profile_name: smoke
