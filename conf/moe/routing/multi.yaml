# @package moe
# SAME: router reads W_m [masked mean of the branch's visual tokens; text CLS]
routing: multi
