# Table 2 (tab:moe_type): MoE routing conditions. Rows -> overrides on top of `+experiment=moe_routing`.
id: moe_routing
title: "Table 2: MoE routing conditions"
paper_label: tab:moe_type
row_header: "Routing condition"
experiment: moe_routing
init: pretrained      # every run row but 'same_wo_pretrain' starts from the profile's VLN-pretrained checkpoint
notes:
  - "Ablation setup shared by Tables 2, 3, 6 and 7: multi-task tuning on R2R, REVERIE and ObjectNav (the three tasks these tables report), 8 experts top-2 on the visual query, DAgger, one task per batch, lambda = 0.8, VLN-pretrained initialisation. Its SAME row is one run, reused by the other three tables (the paper prints identical numbers there)."
  - "'w/o Pretrain' changes only the initialisation. The other rows start from the checkpoint of the profile's VLN pretraining stage (`python -m samenav.pretrain`: MLM, MRC, SAP and OG on the training houses, docs/pretraining.md; MoE rows upcycle its dense weights), as SAME starts from ScaleVLN's pretrained DUET. 'w/o Pretrain' starts from no VLN pretraining: no `init_from`, every weight random, the text encoder included (`model.text_init=null`). The paper's starts from LXMERT, a general vision-language model, which has no counterpart here."
groups:
  - {label: "R2R (Val Unseen)", split: val_unseen, task: r2r, metrics: [tl, ne, sr, spl]}
  - {label: "REVERIE (Val Unseen)", split: val_unseen, task: reverie, metrics: [tl, ne, sr, spl]}
  - {label: "ObjectNav-MP3D (Val)", split: val_unseen, task: objnav, metrics: [tl, ne, sr, spl]}
rows:
  - id: wo_moe
    label: "w/o MoE"
    overrides: [moe/routing=none]
    paper: [[11.76, 2.98, 73.09, 65.79], [13.17, 5.90, 40.39, 35.40], [16.13, 3.16, 72.31, 42.72]]
  - id: token
    label: "Token-wise: token embedding"
    overrides: [moe/routing=token]
    paper: [[13.28, 2.98, 73.99, 64.81], [16.78, 5.60, 43.45, 35.40], [15.69, 3.04, 74.38, 44.97]]
  - id: task
    label: "Task-wise: task embedding"
    overrides: [moe/routing=task]
    paper: [[12.98, 3.13, 72.84, 64.81], [14.90, 5.71, 43.71, 36.58], [14.96, 3.17, 71.13, 43.88]]
  - id: text
    label: "Task-wise: text [CLS]"
    overrides: [moe/routing=text]
    paper: [[14.45, 2.92, 74.67, 64.12], [19.22, 5.46, 45.50, 36.56], [15.63, 3.11, 71.32, 42.75]]
  - id: text_task
    label: "  text [CLS] w/ task embedding"
    overrides: [moe/routing=text_task]
    paper: [[15.80, 2.95, 73.61, 62.80], [21.50, 5.44, 43.85, 34.10], [18.26, 3.00, 72.40, 39.98]]
  - id: same
    label: "SAME (multimodal state)"
    overrides: []
    reference: true
    paper: [[13.51, 2.90, 73.69, 64.92], [16.32, 5.38, 45.67, 37.95], [15.60, 3.10, 71.43, 43.39]]
  - id: multi_task
    label: "  SAME w/ task embedding"
    overrides: [moe/routing=multi_task]
    paper: [[14.00, 2.89, 74.50, 64.66], [17.65, 5.66, 42.32, 33.61], [17.20, 2.86, 73.39, 42.07]]
  - id: same_wo_pretrain
    label: "  SAME w/o pretrain"
    overrides: [init_from=null, model.text_init=null]
    init: none
    note: "initialisation only; see the notes"
    paper: [[14.71, 4.66, 59.05, 49.02], [14.19, 6.26, 38.43, 32.40], [19.93, 3.08, 70.94, 38.48]]
figure_metrics: [sr, spl]
claims:
  - text: "SAME routing gives the best REVERIE SR and SPL"
    best: {row: same, keys: [val_unseen/reverie/sr, val_unseen/reverie/spl]}
  - text: "SAME has the highest SPL averaged over the three tasks"
    best: {row: same, keys: [val_unseen/r2r/spl, val_unseen/reverie/spl, val_unseen/objnav/spl], reduce: mean}
  - text: "VLN pretraining helps every task: SAME beats SAME w/o pretrain on R2R, REVERIE and ObjectNav SR"
    better: {row: same, than: [same_wo_pretrain], keys: [val_unseen/r2r/sr, val_unseen/reverie/sr, val_unseen/objnav/sr]}
  - text: "Every MoE routing beats the dense multi-task DUET on REVERIE SR"
    worst: {row: wo_moe, key: val_unseen/reverie/sr, among: [token, task, text, text_task, same, multi_task], strict: true}
  - text: "Adding the task embedding to the router hurts REVERIE SR (text vs text+task)"
    better: {row: text, than: [text_task], key: val_unseen/reverie/sr}
  - text: "Adding the task embedding to the router hurts REVERIE SR (SAME vs SAME+task)"
    better: {row: same, than: [multi_task], key: val_unseen/reverie/sr}
