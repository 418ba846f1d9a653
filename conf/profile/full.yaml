# @package _global_
# The paper's sizes (docs/model.md, docs/architecture.md): paper world, 768-hidden DUET backbone, batch 16, 20k iterations, lr 1e-5.
# Meant for a GPU (trainer=gpu) or a cluster (trainer=ddp).
defaults:
  - override /model: duet_base
data:
  world_preset: paper
  batch_size: 16
  val_batch_size: 64
  val_max_episodes: null
trainer:
  max_steps: 20000
  val_check_interval: 1000
  log_every_n_steps: 50
callbacks:
  last:
    every_n_train_steps: 500
optim:
  lr: 1.0e-5
profile_name: full
