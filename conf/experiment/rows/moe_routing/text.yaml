# @package _global_
# Table 2 row 'text' (experiments/specs/moe_routing.yaml).
defaults:
  - override /moe/routing: text
