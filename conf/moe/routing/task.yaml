# @package moe
# task-wise MoE: router reads Embedding(task id)
routing: task
