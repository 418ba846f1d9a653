# @package moe
# router reads the instruction [CLS]
routing: text
