# @package _global_
# Table 2 row 'same_wo_pretrain' (experiments/specs/moe_routing.yaml, `init: none`): SAME from no VLN pretraining.
# Every other run row of the table starts from the profile's VLN-pretrained checkpoint, which the table sweep
# (samenav.tables.reproduce) passes as init_from; this row gets none, and its text encoder starts random too
# (model.text_init=null) instead of the profile's. The paper's row starts from LXMERT, which has no counterpart here.
init_from: null
model:
  text_init: null
