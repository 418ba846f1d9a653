# Table 7 (tab:balance): MoE load-balancing coefficient lambda. Rows -> overrides on top of `+experiment=balance`.
id: balance
title: "Table 7: MoE balance coefficient lambda"
paper_label: tab:balance
row_header: "lambda"
experiment: balance
init: pretrained      # the run rows start from the profile's VLN-pretrained checkpoint (docs/tables.md)
notes:
  - "Same ablation setup as Table 2 with SAME routing; the lambda = 0.8 row is Table 2's SAME run."
  - "Loss = DAgger CE + lambda * balance loss (Switch form N * sum_i F_i D_i)."
groups:
  - {label: "R2R (Val Unseen)", split: val_unseen, task: r2r, metrics: [tl, ne, sr, spl]}
  - {label: "REVERIE (Val Unseen)", split: val_unseen, task: reverie, metrics: [tl, ne, sr, spl]}
  - {label: "ObjectNav-MP3D (Val)", split: val_unseen, task: objnav, metrics: [tl, ne, sr, spl]}
rows:
  - id: lambda_0_2
    label: "0.2"
    overrides: [moe.balance_coef=0.2]
    paper: [[12.63, 2.91, 73.61, 65.73], [15.47, 5.55, 42.86, 35.22], [15.25, 3.13, 71.79, 43.51]]
  - id: lambda_0_5
    label: "0.5"
    overrides: [moe.balance_coef=0.5]
    paper: [[13.77, 2.89, 74.29, 65.00], [19.45, 5.56, 44.70, 34.89], [18.10, 3.05, 72.26, 40.50]]
  - id: lambda_0_8
    label: "0.8"
    reuse: moe_routing/same
    reference: true
    paper: [[13.51, 2.90, 73.69, 64.92], [16.32, 5.38, 45.67, 37.95], [15.60, 3.10, 71.43, 43.39]]
  - id: lambda_1_0
    label: "1.0"
    overrides: [moe.balance_coef=1.0]
    paper: [[13.56, 3.02, 73.56, 64.52], [16.19, 5.24, 45.81, 37.89], [18.11, 2.67, 74.66, 44.81]]
figure_metrics: [sr, spl]
claims:
  - text: "lambda = 0.2 is worst (lowest REVERIE SR)"
    worst: {row: lambda_0_2, key: val_unseen/reverie/sr}
  - text: "The default lambda = 0.8 beats lambda = 0.2 on REVERIE SR and SPL"
    better: {row: lambda_0_8, than: [lambda_0_2], keys: [val_unseen/reverie/sr, val_unseen/reverie/spl]}
