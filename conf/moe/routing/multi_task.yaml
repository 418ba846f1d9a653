# @package moe
# SAME + task embedding
routing: multi_task
