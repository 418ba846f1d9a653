# @package moe
# experts Linear(h, h) for the visual W_q of the visual->text cross-attention
position: query
