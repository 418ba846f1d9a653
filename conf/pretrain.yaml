# python -m samenav.pretrain — pretrain the dense DUET backbone with DUET's proxy tasks (docs/pretraining.md), then
# fine-tune with `python -m samenav.train init_from=<run dir>/policy.pt`. Every key is a Hydra override:
# `profile=smoke|quick|full` (conf/pretrain/profile), `+experiment=scalevln` (conf/pretrain/experiment),
# `proxy.tasks.og=0`, `proxy.mlm_mask_rate=0.2`, `data.sources={r2r: 1}`, `-m seed=0,1`.
# Resume a killed run: `ckpt_path=last hydra.run.dir=<its run dir>` (a cached run: the same command again).
defaults:
  - paths: default
  - hydra: default
  - model: small
  - optim: adamw           # training's optimizer and schedule nodes, with DUET's pretraining values below
  - lr_schedule: default
  - trainer: cpu
  - logger: wandb          # wandb (offline unless you logged in) + CSV; logger=csv for CSV only
  - callbacks: default
  - _self_
  - pretrain/profile: quick

task_name: pretrain
seed: 0
run_name: ${samenav.run_name:${task_name},${seed}}   # loggers' run name, group and tags, as in conf/train.yaml
run_group: ${samenav.run_group:${task_name}}
run_tags: ${samenav.run_tags:${oc.select:profile_name,null}}
torch_threads: null
matmul_precision: highest
ckpt_path: null            # a .ckpt to resume from, or `last` (this run dir's checkpoints/last.ckpt)
overwrite: false           # true: a fresh run may replace the finished run in its folder (docs/runs.md)
init_from: null            # weights to start from (e.g. a converted DUET checkpoint)
init_source: auto          # its format: auto (read from the file) | samenav | duet | scalevln | same
cache: false               # true: the run folder is data/pretrained/<profile>-<config key>; a finished one is reused

data:
  _target_: samenav.pretrain.data.PretrainDataModule
  root: null               # a DUET-style data folder; null = the embedded world under world_dir
  world_preset: small
  world_seed: 0
  world_dir: ${paths.data_dir}/world-${data.world_preset}-seed${data.world_seed}
  sources:                 # one sampler per source, one source per batch, drawn with these ratios (training splits)
    scalevln: 2            # ScaleVLN-style augmentation (its own houses)
    r2r: 1
    reverie: 1             # the object-grounding source (og runs on reverie / soon batches only)
  heldout_fraction: 0.05   # training episodes set aside (training houses) for the held-out proxy metric
  heldout_max_episodes: 64 # per source
  mrc_targets: null        # per-view class distributions (36, C) keyed like the view features; null = the world's own
  mrc_temperature: null    # the generated world's classifier temperature (null = 0.1)
  batch_size: 16
  val_batch_size: 32
  num_workers: 0
  batching: sequential
  seed: ${seed}
  angle_feat_size: ${model.angle_feat_dim}
  feature_cache_size: 8192

proxy:
  tasks:                   # mix ratios: each step runs one task drawn with these weights (DUET's REVERIE recipe 1:1:1:1)
    mlm: 1
    mrc: 1
    sap: 1
    og: 1
  mlm_mask_rate: 0.15      # BERT: 15% of word pieces, 80% [MASK] / 10% random / 10% kept
  mrc_mask_rate: 0.15      # DUET's mrc_mask_prob
  sap_ends: [0.2, 0.4, 0.4]  # SAP walks end at the path end / earlier on the path / off the path (DUET's shares)

optim:                     # DUET / ScaleVLN: AdamW 5e-5, betas (0.9, 0.98), weight decay 0.01, linear decay
  lr: 5.0e-5
  weight_decay: 0.01
  betas: [0.9, 0.98]
lr_schedule:
  name: linear

trainer:
  gradient_clip_val: 5.0   # DUET's pretraining grad_norm

callbacks:
  best:
    monitor: heldout/score # mean held-out top-1 accuracy over sources and tasks (percent)
  routing: null            # dense: no routers

hydra:
  help:
    header: "usage: python -m samenav.pretrain [GROUP=OPTION ...] [KEY=VALUE ...] [-m] [--cfg job]\n\
      profile=smoke|quick|full and +experiment=scalevln|duet_reverie pick conf/pretrain/profile and\
      \ conf/pretrain/experiment (the training groups of those names do not apply); docs/pretraining.md\n"
