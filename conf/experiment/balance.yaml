# @package _global_
# Table 7 (tab:balance): lambda of L = L_DAgger + lambda * L_balance. The ablation setup of Table 2 with SAME routing.
#   python -m samenav.train +experiment=balance       # reference row: lambda = 0.8 (= Table 2's SAME)
#   python -m samenav.train -m +experiment=balance    # the whole table (4 runs)
defaults:
  - base/ablation
  - _self_

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/balance/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      moe.balance_coef: 0.2,0.5,0.8,1.0
