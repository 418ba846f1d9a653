# @package _global_
# A CPU-sized run (2 cores, about 30 min of training; the runs behind it: docs/results.md): the small world (40 training
# houses + 60 ScaleVLN houses), the tiny model trained from scratch for a fixed 1800 steps at a learning rate fit for
# it (after a short warmup it holds, then decays over the last 30% of the steps), both cores as two data-parallel
# ranks of 16 episodes. A fixed step budget makes the run a function of (code, config, seed): a slower machine takes
# longer instead of learning less. profile=quick_time is the same run on a 28-minute wall-clock budget (exploration
# only: its record says budget: time and the tables refuse it). Attention dropout is off: with
# it, attention leaves the fused CPU kernel of scaled_dot_product_attention (attention costs up to twice as much);
# every other dropout of the model is kept. DAgger weighs its teacher-forced rollout 0.5 (the paper: 0.2); the paper's
# tables (+experiment=...) and any algo=... on the command line use their own algorithm.
# On a GPU: profile=quick trainer=gpu.
defaults:
  - override /model: tiny
  - override /trainer: cpu_ddp
  - override /algo: dagger_quick   # DAgger, teacher-forced rollout weighted 0.5 (see conf/algo/dagger_quick.yaml)
model:
  attn_dropout: 0.0
data:
  world_preset: small
  batch_size: 16             # per rank
  val_batch_size: 32
  val_max_episodes: 48
  val_splits: [val_unseen]   # the selection score reads val_unseen only; the final evaluation covers every split
trainer:
  max_steps: 1800           # the training budget, about 28 minutes on 2 cores; the final evaluation follows
  max_time: null            # a step budget (see quick_time.yaml for the wall-clock one)
  val_check_interval: 250
  log_every_n_steps: 10
callbacks:
  last:
    every_n_train_steps: 50
optim:
  lr: 2.0e-3                 # the tiny model from scratch: a high rate after 30 warmup steps
lr_schedule:
  warmup_steps: 30
  name: linear               # hold 2e-3 for the first 70% of the steps, then decay to 1e-4 as they end
  clock: steps
  decay_steps: 540           # the last 30% of trainer.max_steps (change both together)
  decay_fraction: null
  final: 0.05
profile_name: quick
