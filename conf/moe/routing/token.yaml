# @package moe
# token-wise MoE: every layer routes every token (Shazeer et al.)
routing: token
