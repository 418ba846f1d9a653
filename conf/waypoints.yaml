# python -m samenav.train.waypoints — the learned candidate waypoint predictor (docs/continuous.md).
# Every key is a Hydra override: world.preset=small, max_steps=2000, model.channels=96, evaluate.r2r_ce=false.
defaults:
  - paths: default
  - hydra: default
  - _self_

task_name: waypoints
seed: 0
torch_threads: 1           # intra-op threads (the network is small: more threads only contend)
world:                     # the generated world it trains on (training houses) and is measured on (held-out houses)
  preset: tiny
  seed: 0
  dir: ${paths.data_dir}/world-${world.preset}-seed${world.seed}
samples:
  jitter_per_viewpoint: 3  # free positions drawn around each viewpoint besides the viewpoint itself
  jitter_radius: 1.0       # metres
target:                    # Gaussian heat-map targets at the navigable viewpoints (waypoint_model.TargetConfig)
  sigma_angle: 3.0         # heading bins (3 deg each)
  sigma_distance: 1.0      # distance bins (0.25 m each)
  min_distance: 0.75       # metres: nearer viewpoints are where the agent already is
model:                     # waypoint_model.ModelConfig: a circular 1D CNN over the 120 heading bins
  channels: 32
  layers: 5
  kernel: 5
  view_channels: 16
optim:
  lr: 2.0e-3
  weight_decay: 1.0e-4
batch_size: 32
max_steps: 400             # fixed steps (same seed, same weights)
trainer:                   # Lightning Trainer arguments
  accelerator: cpu
  devices: 1
  log_every_n_steps: 10
  enable_progress_bar: false
  enable_checkpointing: false
  enable_model_summary: false
  val_check_interval: null
  check_val_every_n_epoch: 1
evaluate:
  r2r_ce: true             # R2R-CE with each predictor: reference follower and random choice, held-out episodes
  max_episodes: 48
hydra:
  help:
    app_name: python -m samenav.train.waypoints
