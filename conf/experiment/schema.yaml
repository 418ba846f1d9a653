# @package _global_
# Table 6 (tab:schema): training algorithm x batch composition (imitation | DAgger) x (mixed | one task per batch).
# The ablation setup of Table 2 with SAME routing.
#   python -m samenav.train +experiment=schema       # reference row: DAgger, sequential (= Table 2's SAME)
#   python -m samenav.train -m +experiment=schema    # the whole table (2 x 2 = 4 runs)
defaults:
  - base/ablation
  - _self_

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/schema/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      algo: imitation,dagger
      data.batching: mix,sequential
