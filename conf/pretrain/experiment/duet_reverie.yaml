# @package _global_
# DUET's REVERIE pretraining recipe: REVERIE's training split, MLM, MRC, SAP and OG at 1:1:1:1, MRC masking the
# read panorama's objects as well as its views (DUET masks both at its mrc_mask_prob).
#   python -m samenav.pretrain +experiment=duet_reverie
data:
  sources:
    scalevln: 0
    r2r: 0
    reverie: 1
proxy:
  mrc_obj_mask_rate: 0.15  # objects masked for MRC (absent from conf/pretrain.yaml: views only)
