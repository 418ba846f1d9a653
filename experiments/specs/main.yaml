# Table 4 (tab:discrete): all tasks in the discrete environment. Rows -> overrides on top of `+experiment=main`.
# Rows SF ... ScaleVLN are separate models per task, MT-RCM and NaviLLM unified models: published numbers, never run.
id: main
title: "Table 4: all tasks in the discrete environment"
paper_label: tab:discrete
row_header: "Method"
experiment: main
init: pretrained      # the run rows start from the profile's VLN-pretrained checkpoint (docs/tables.md)
notes:
  - "SAME vs the multi-task DUET baseline (ScaleVLN-dagger: the same training without MoE), both starting from the profile's VLN-pretrained checkpoint (as both start from ScaleVLN's pretrained DUET in the paper) and tuned on the seven-task mixture ScaleVLN : R2R : RxR-EN : CVDN : REVERIE : SOON : ObjectNav = 10:1:1:1:1:1:2, one task per batch, DAgger, lambda = 0.8."
  - "The other rows are published numbers of other methods (separate models per task, then MT-RCM and NaviLLM as unified models); they are not rerun."
  - "'Val' of CVDN and ObjectNav is the held-out (val_unseen) split; 'Test unseen' is the procedural world's test split, scored locally (the paper's test numbers come from leaderboards)."
groups:
  - {label: "CVDN Val", split: val_unseen, task: cvdn, metrics: [gp]}
  - {label: "CVDN Test", split: test, task: cvdn, metrics: [gp]}
  - {label: "RxR-EN Val unseen", split: val_unseen, task: rxr_en, metrics: [sr, ndtw]}
  - {label: "R2R Val unseen", split: val_unseen, task: r2r, metrics: [sr, spl]}
  - {label: "R2R Test unseen", split: test, task: r2r, metrics: [sr, spl]}
  - {label: "SOON Val unseen", split: val_unseen, task: soon, metrics: [sr, spl]}
  - {label: "SOON Test unseen", split: test, task: soon, metrics: [sr, spl]}
  - {label: "REVERIE Val unseen", split: val_unseen, task: reverie, metrics: [sr, spl]}
  - {label: "REVERIE Test unseen", split: test, task: reverie, metrics: [sr, spl]}
  - {label: "ObjectNav-MP3D Val", split: val_unseen, task: objnav, metrics: [sr, spl]}
rows:
  - id: sf
    label: "SF"
    paper_only: true
    paper: [[null], [null], [null, null], [36, null], [35, 28], [null, null], [null, null], [null, null], [null, null], [null, null]]
  - id: rcm
    label: "RCM"
    paper_only: true
    paper: [[null], [null], [null, null], [43, null], [43, 38], [null, null], [null, null], [9.3, 7.0], [7.8, 6.7], [null, null]]
  - id: envdrop
    label: "EnvDrop"
    paper_only: true
    paper: [[null], [null], [null, null], [52, 48], [51, 47], [null, null], [null, null], [null, null], [null, null], [null, null]]
  - id: prevalent
    label: "PREVALENT"
    paper_only: true
    paper: [[3.15], [2.44], [null, null], [58, 53], [54, 51], [null, null], [null, null], [null, null], [null, null], [null, null]]
  - id: vlnbert
    label: "VLN-BERT"
    paper_only: true
    paper: [[null], [null], [null, null], [63, 57], [63, 57], [null, null], [null, null], [25.5, 21.1], [24.6, 19.5], [null, null]]
  - id: hamt
    label: "HAMT"
    paper_only: true
    paper: [[5.13], [5.58], [56.4, 63.0], [66, 61], [65, 60], [null, null], [null, null], [33.0, 30.2], [30.4, 26.7], [null, null]]
  - id: hop_plus
    label: "HOP+"
    paper_only: true
    paper: [[null], [null], [null, null], [67, 61], [66, 60], [null, null], [null, null], [36.1, 31.1], [33.8, 28.2], [null, null]]
  - id: duet
    label: "DUET"
    paper_only: true
    paper: [[null], [null], [null, null], [72, 60], [69, 59], [36.3, 22.6], [33.4, 21.4], [47.0, 33.7], [52.5, 36.1], [null, null]]
  - id: autovln
    label: "AutoVLN"
    paper_only: true
    paper: [[null], [null], [null, null], [null, null], [null, null], [41.0, 30.7], [40.4, 27.9], [55.9, 40.9], [55.2, 38.9], [null, null]]
  - id: bevbert
    label: "BEVBert"
    paper_only: true
    paper: [[null], [null], [66.7, 69.6], [75, 64], [73, 62], [null, null], [null, null], [51.8, 36.4], [52.8, 36.4], [null, null]]
  - id: gridmm
    label: "GridMM"
    paper_only: true
    paper: [[null], [null], [null, null], [75, 64], [73, 62], [null, null], [null, null], [null, null], [null, null], [null, null]]
  - id: ver
    label: "VER"
    paper_only: true
    paper: [[null], [null], [null, null], [76, 65], [76, 66], [null, null], [null, null], [56.0, 39.7], [56.8, 38.8], [null, null]]
  - id: goat
    label: "GOAT"
    paper_only: true
    paper: [[null], [null], [68.2, 66.8], [78, 68], [75, 65], [40.4, 28.1], [40.5, 25.2], [53.4, 36.7], [57.7, 40.5], [null, null]]
  - id: scalevln
    label: "ScaleVLN"
    paper_only: true
    paper: [[6.12], [6.97], [null, null], [79, 70], [77, 68], [null, null], [null, null], [57.0, 41.8], [56.1, 39.5], [null, null]]
  - id: mt_rcm
    label: "MT-RCM (unified)"
    paper_only: true
    paper: [[4.65], [3.91], [null, null], [47, 41], [45, 40], [null, null], [null, null], [null, null], [null, null], [null, null]]
  - id: navillm
    label: "NaviLLM (unified)"
    paper_only: true
    paper: [[6.16], [7.90], [null, null], [67, 59], [68, 60], [38.3, 29.2], [35.0, 26.3], [42.2, 35.7], [39.8, 32.3], [null, null]]
  - id: scalevln_dagger
    label: "ScaleVLN-dagger (multi-task DUET, no MoE)"
    overrides: [moe/routing=none]
    paper: [[5.93], [null], [46.7, 49.7], [76, 67], [null, null], [33.2, 25.4], [null, null], [41.9, 34.4], [null, null], [72.3, 43.4]]
  - id: same
    label: "SAME"
    overrides: []
    reference: true
    paper: [[6.94], [7.07], [50.5, 51.2], [76, 66], [74, 64], [36.1, 25.4], [38.2, 27.1], [46.4, 36.1], [48.6, 37.1], [76.3, 42.7]]
figure_metrics: [gp, sr, spl, ndtw]
claims:
  - text: "SAME beats the multi-task DUET baseline on SR averaged over the tasks (the paper: +3 SR on average)"
    better:
      row: same
      than: [scalevln_dagger]
      keys: [val_unseen/rxr_en/sr, val_unseen/r2r/sr, val_unseen/soon/sr, val_unseen/reverie/sr, val_unseen/objnav/sr]
      reduce: mean
  - text: "SAME beats the multi-task DUET baseline on CVDN GP"
    better: {row: same, than: [scalevln_dagger], key: val_unseen/cvdn/gp}
  - text: "SAME beats the multi-task DUET baseline on REVERIE SR (coarse-grained VLN gains most from MoE)"
    better: {row: same, than: [scalevln_dagger], key: val_unseen/reverie/sr}
  - text: "SAME beats the multi-task DUET baseline on RxR-EN SR and nDTW"
    better: {row: same, than: [scalevln_dagger], keys: [val_unseen/rxr_en/sr, val_unseen/rxr_en/ndtw]}
