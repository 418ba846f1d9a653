# @package _global_
# Table 3 (tab:moe_position): where the experts sit. The ablation setup of Table 2 with SAME routing.
#   python -m samenav.train +experiment=moe_position       # reference row: visual-query experts (= Table 2's SAME)
#   python -m samenav.train -m +experiment=moe_position    # the whole table (3 runs)
defaults:
  - base/ablation
  - _self_

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/moe_position/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      moe/position: ffn,query,kv
