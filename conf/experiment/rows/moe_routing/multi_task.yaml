# @package _global_
# Table 2 row 'multi_task' (experiments/specs/moe_routing.yaml).
defaults:
  - override /moe/routing: multi_task
