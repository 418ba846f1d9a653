# @package _global_
# Table 2 row 'text_task' (experiments/specs/moe_routing.yaml).
defaults:
  - override /moe/routing: text_task
