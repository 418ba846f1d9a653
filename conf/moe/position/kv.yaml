# @package moe
# experts Linear(h, h) for the textual W_k and W_v of the cross-attention
position: kv
