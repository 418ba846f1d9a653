# @package _global_
# A CPU-sized run (2 cores, <= 30 min of training): the small world, the small model (MiniLM-initialised text
# encoder), a higher learning rate than the paper's because most of the model starts from scratch.
defaults:
  - override /model: small
data:
  world_preset: small
  batch_size: 8
  val_batch_size: 32
  val_max_episodes: 48
  val_splits: [val_unseen]   # the selection score reads val_unseen only; the final evaluation covers every split
trainer:
  max_steps: 100000
  max_time: "00:00:25:00"    # training wall time; validation at the end and the final evaluation follow
  val_check_interval: 250
  log_every_n_steps: 10
callbacks:
  last:
    every_n_train_steps: 50
optim:
  lr: 1.0e-4
profile_name: quick
