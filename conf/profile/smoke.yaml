# @package _global_
# Proves the whole path in CI time: the tiny world, the tiny model, a handful of steps (well under a minute).
defaults:
  - override /model: tiny
data:
  world_preset: tiny
  batch_size: 4
  val_batch_size: 8
  val_max_episodes: 4
trainer:
  max_steps: 4
  val_check_interval: 4
  log_every_n_steps: 1
callbacks:
  last:
    every_n_train_steps: 2
eval_max_episodes: 8       # the final evaluation looks at the first 8 episodes of every task and split
optim:
  lr: 1.0e-4
profile_name: smoke
