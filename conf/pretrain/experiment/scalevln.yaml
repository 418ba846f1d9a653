# @package _global_
# ScaleVLN's pretraining recipe: R2R's training split with the ScaleVLN-style augmentation, MLM and SAP at 1:1.
#   python -m samenav.pretrain +experiment=scalevln
data:
  sources:
    scalevln: 1
    r2r: 1
    reverie: 0
proxy:
  tasks:
    mlm: 1
    mrc: 0
    sap: 1
    og: 0
