# @package _global_
# Table 7 (tab:balance): lambda of L = L_DAgger + lambda * L_balance. The ablation setup of Table 2 with SAME routing.
#   python -m samenav.train +experiment=balance       # reference row: lambda = 0.8 (= Table 2's SAME)
#   python -m samenav.train -m +experiment=balance    # the whole table (4 runs)
defaults:
  - override /data: r2r_reverie_objnav
  - override /moe/routing: multi
  - override /moe/position: query
  - override /algo: dagger

moe:
  num_experts: 8
  top_k: 2
  balance_coef: 0.8
data:
  batching: sequential
  # all seven ratios spelled out: a data config's train_tasks merges into seven_tasks', so unlisted tasks would stay in
  train_tasks: {scalevln: 0, r2r: 1, rxr_en: 0, cvdn: 0, reverie: 1, soon: 0, objnav: 1}
  val_tasks: [r2r, reverie, objnav]

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/balance/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      moe.balance_coef: 0.2,0.5,0.8,1.0
