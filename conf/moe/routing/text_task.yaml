# @package moe
# router reads [CLS] + task embedding
routing: text_task
