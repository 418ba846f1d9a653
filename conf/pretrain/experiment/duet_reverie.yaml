# @package _global_
# DUET's REVERIE pretraining recipe: REVERIE's training split, MLM, MRC, SAP and OG at 1:1:1:1.
#   python -m samenav.pretrain +experiment=duet_reverie
data:
  sources:
    scalevln: 0
    r2r: 0
    reverie: 1
