# @package _global_
# The `quick` run on a wall-clock budget instead of a step budget: 28 minutes of training (validation included), the
# learning rate held, then decayed over the last 30% of that time. For exploration: the step count (and so the
# result) depends on the machine, so its record says budget: time and samenav.tables refuses it.
defaults:
  - quick
  - _self_
trainer:
  max_steps: 100000
  max_time: "00:00:28:00"
lr_schedule:
  clock: time
  decay_steps: null
  decay_fraction: 0.3
profile_name: quick_time
