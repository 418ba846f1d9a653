# @package moe
# dense DUET, no experts
routing: none
