# @package _global_
# Table 1 (tab:multitasks): DUET without MoE trained on six mixtures of R2R / REVERIE / ObjectNav, every row evaluated
# on all three tasks (tasks a row did not train on are zero-shot on held-out data).
#   python -m samenav.train +experiment=data_mixture       # reference row: R2R + REVERIE + MP3D
#   python -m samenav.train -m +experiment=data_mixture    # the whole table (6 runs)
# A mixture is the ratios of data=r2r_reverie_objnav with the dropped tasks at 0 (the datamodule skips them). The six
# rows are not a Cartesian product of ratios, so the sweep runs over conf/experiment/rows/data_mixture/ (one file per
# row, the same overrides as experiments/specs/data_mixture.yaml).
defaults:
  - base/ablation
  - override /moe/routing: none
  - _self_

init_from: null            # the paper starts Table 1 from a general vision-language model, not VLN pretraining

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/data_mixture/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +experiment/rows/data_mixture: r2r,reverie,objnav,r2r_objnav,reverie_objnav,all
