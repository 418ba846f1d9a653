# @package moe
# experts = full FFN sub-layers of the visual stream
position: ffn
