# @package _global_
# The CPU-sized pretraining every quick table row that asks for the pretrained initialisation starts from: the
# small world, the tiny model of the quick fine-tuning profile (attention dropout off, as there), a fixed step count
# sized to about 20 minutes on 2 CPU cores, cached under a key of this config (cache: true) so one
# checkpoint serves every row. Both cores as two data-parallel ranks of 16 episodes, as the quick fine-tuning runs.
defaults:
  - override /model: tiny
  - override /trainer: cpu_ddp
model:
  attn_dropout: 0.0
data:
  world_preset: small
  batch_size: 16
  val_batch_size: 32
  heldout_max_episodes: 48
trainer:
  max_steps: 4000          # a fixed budget of a quarter-hour or so on 2 idle cores (docs/pretraining.md)
  val_check_interval: 500
  log_every_n_steps: 10
callbacks:
  last:
    every_n_train_steps: 50
optim:
  lr: 1.0e-3               # a tiny model from scratch takes a far higher rate than DUET's 5e-5 on a BERT start
lr_schedule:
  name: linear
  warmup_steps: 50
  final: 0.05
cache: true
profile_name: quick
