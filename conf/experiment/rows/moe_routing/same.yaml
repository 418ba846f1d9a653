# @package _global_
# Table 2 row 'same' (experiments/specs/moe_routing.yaml): SAME, the experiment's own config.
{}
