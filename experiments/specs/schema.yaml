# Table 6 (tab:schema): training algorithm x batch composition. Rows -> overrides on top of `+experiment=schema`.
id: schema
title: "Table 6: training schema (algorithm x batch composition)"
paper_label: tab:schema
row_header: "Algorithm, batch"
experiment: schema
init: pretrained      # the run rows start from the profile's VLN-pretrained checkpoint (docs/tables.md)
notes:
  - "Same ablation setup as Table 2 with SAME routing; the DAgger + sequential row is Table 2's SAME run."
  - "Imitation = teacher-forced rollouts only; DAgger = teacher-forced (weight 0.2) + sampled rollouts with expert labels. Mix = tasks mixed inside a batch; Sequential = one task per batch."
groups:
  - {label: "R2R (Val Unseen)", split: val_unseen, task: r2r, metrics: [tl, ne, sr, spl]}
  - {label: "REVERIE (Val Unseen)", split: val_unseen, task: reverie, metrics: [tl, ne, sr, spl]}
  - {label: "ObjectNav-MP3D (Val)", split: val_unseen, task: objnav, metrics: [tl, ne, sr, spl]}
rows:
  - id: imitation_mix
    label: "Imitation, Mix"
    overrides: [algo=imitation, data.batching=mix]
    paper: [[13.77, 3.82, 65.51, 56.57], [19.02, 5.79, 35.64, 28.15], [31.31, 2.64, 75.83, 26.77]]
  - id: imitation_seq
    label: "Imitation, Sequential"
    overrides: [algo=imitation, data.batching=sequential]
    paper: [[9.35, 4.23, 61.09, 58.88], [9.24, 7.37, 28.37, 26.42], [26.57, 3.51, 71.70, 24.06]]
  - id: dagger_mix
    label: "DAgger, Mix"
    overrides: [algo=dagger, data.batching=mix]
    paper: [[16.09, 4.07, 62.36, 52.18], [25.05, 5.89, 30.45, 21.91], [27.57, 2.81, 74.85, 31.70]]
  - id: dagger_seq
    label: "DAgger, Sequential"
    reuse: moe_routing/same
    reference: true
    paper: [[13.51, 2.90, 73.69, 64.92], [16.32, 5.38, 45.67, 37.95], [15.60, 3.10, 71.43, 43.39]]
figure_metrics: [sr, spl]
claims:
  - text: "DAgger + sequential batches is best: highest SR and SPL on R2R and REVERIE and highest ObjectNav SPL"
    best: {row: dagger_seq, keys: [val_unseen/r2r/sr, val_unseen/r2r/spl, val_unseen/reverie/sr, val_unseen/reverie/spl, val_unseen/objnav/spl]}
  - text: "With sequential batches, DAgger beats imitation on SR and SPL of R2R and REVERIE and on ObjectNav SPL"
    better: {row: dagger_seq, than: [imitation_seq], keys: [val_unseen/r2r/sr, val_unseen/r2r/spl, val_unseen/reverie/sr, val_unseen/reverie/spl, val_unseen/objnav/spl]}
  - text: "Mixing tasks inside a batch hurts DAgger (R2R and REVERIE SR)"
    better: {row: dagger_seq, than: [dagger_mix], keys: [val_unseen/r2r/sr, val_unseen/reverie/sr]}
