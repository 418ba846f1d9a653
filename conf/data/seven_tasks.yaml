# The paper's seven-task mixture (docs/architecture.md): one task per batch, drawn with
# ScaleVLN : R2R : RxR-EN : CVDN : REVERIE : SOON : ObjectNav = 10 : 1 : 1 : 1 : 1 : 1 : 2.
defaults:
  - layout: samenav        # data/layout=duet|scalevln|same: a release's file names (conf/data/layout/, docs/data.md)
  - _self_
_target_: samenav.data.datamodule.NavDataModule
root: null                 # a DUET-style data folder; null = the embedded world under world_dir (generated on first use)
world_preset: small        # the profile sets it
world_seed: 0
world_dir: ${paths.data_dir}/world-${data.world_preset}-seed${data.world_seed}
train_tasks:
  scalevln: 10
  r2r: 1
  rxr_en: 1
  cvdn: 1
  reverie: 1
  soon: 1
  objnav: 2
val_tasks: [r2r, rxr_en, reverie, cvdn, soon, objnav, r2r_ce, objnav_ce]   # *_ce only where the continuous env exists
val_splits: [val_seen, val_unseen]
batch_size: 16
val_batch_size: 32
val_max_episodes: null     # cap per task and split for validation during training (final evaluation uses all)
num_workers: 0
batching: sequential       # sequential (one task per batch) | mix (tasks mixed inside a batch, Table 6)
blind: false               # true: every instruction becomes [CLS] [SEP] (the language-blind control)
seed: ${seed}
angle_feat_size: ${model.angle_feat_dim}
feature_cache_size: 8192
