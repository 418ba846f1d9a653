# Table 3 (tab:moe_position): where the experts sit. Rows -> overrides on top of `+experiment=moe_position`.
id: moe_position
title: "Table 3: MoE expert position"
paper_label: tab:moe_position
row_header: "MoE experts position"
experiment: moe_position
init: pretrained      # the run rows start from the profile's VLN-pretrained checkpoint (docs/tables.md)
notes:
  - "Same ablation setup as Table 2 with SAME routing; the visual-query row is Table 2's SAME run (identical configuration, identical numbers in the paper)."
  - "Query and key/value experts are Linear(h, h); FFN experts are full FFNs (more parameters per expert)."
groups:
  - {label: "R2R (Val Unseen)", split: val_unseen, task: r2r, metrics: [tl, ne, sr, spl]}
  - {label: "REVERIE (Val Unseen)", split: val_unseen, task: reverie, metrics: [tl, ne, sr, spl]}
  - {label: "ObjectNav-MP3D (Val)", split: val_unseen, task: objnav, metrics: [tl, ne, sr, spl]}
rows:
  - id: ffn
    label: "Feed Forward"
    overrides: [moe/position=ffn]
    paper: [[13.18, 3.08, 73.44, 64.86], [16.02, 5.62, 42.77, 35.28], [16.02, 3.09, 71.37, 42.24]]
  - id: query
    label: "Visual Query"
    reuse: moe_routing/same
    reference: true
    paper: [[13.51, 2.90, 73.69, 64.92], [16.32, 5.38, 45.67, 37.95], [15.60, 3.10, 71.43, 43.39]]
  - id: kv
    label: "Textual Key & Value"
    overrides: [moe/position=kv]
    paper: [[15.58, 2.82, 75.35, 63.85], [20.30, 5.36, 45.61, 34.75], [17.57, 3.10, 72.17, 42.67]]
figure_metrics: [sr, spl]
claims:
  - text: "Visual-query experts give the highest SPL on all three tasks"
    best: {row: query, keys: [val_unseen/r2r/spl, val_unseen/reverie/spl, val_unseen/objnav/spl]}
  - text: "FFN experts are surpassed by the attention-based experts on REVERIE SR"
    worst: {row: ffn, key: val_unseen/reverie/sr}
