# Table 1 (tab:multitasks): DUET without MoE, trained on six mixtures of R2R / REVERIE / ObjectNav.
# Rows -> overrides on top of `+experiment=data_mixture`; numbers as printed in SAME.tex (one list per column group).
id: data_mixture
title: "Table 1: DUET (no MoE) trained on different data mixtures"
paper_label: tab:multitasks
row_header: "Training data"
experiment: data_mixture
init: none            # on purpose: the paper starts Table 1 from LXMERT, not from VLN pretraining
notes:
  - "DUET without MoE, DAgger, one task per batch, starting on purpose from no VLN pretraining (`init: none`), as the paper starts this table from LXMERT (a general vision-language model): no `init_from`, the text encoder from the profile's `model.text_init` (null, i.e. random, for the tiny model of `smoke` and `quick` and for `full`'s duet_base; MiniLM for `model=small`), every other weight random."
  - "Every row is evaluated on all three tasks; cells of tasks the row did not train on are zero-shot on held-out data (gray in the paper, italic here)."
  - "The paper renders R2R/REVERIE in Habitat for this table; the procedural world has one renderer, so there is no image-domain gap to reproduce."
  - "ObjectNav-MP3D 'Val' is the held-out (val_unseen) split of the procedural world."
groups:
  - {label: "R2R (Val Unseen)", split: val_unseen, task: r2r, metrics: [tl, ne, sr, spl]}
  - {label: "REVERIE (Val Unseen)", split: val_unseen, task: reverie, metrics: [tl, ne, sr, spl]}
  - {label: "ObjectNav-MP3D (Val)", split: val_unseen, task: objnav, metrics: [tl, ne, sr, spl]}
rows:
  - id: r2r
    label: "R2R"
    overrides: [data.train_tasks.reverie=0, data.train_tasks.objnav=0]
    zero_shot: [reverie, objnav]
    paper: [[14.33, 3.82, 67, 55], [19.61, 7.55, 39, 28], [15.30, 4.69, 55, 24]]
  - id: reverie
    label: "REVERIE"
    overrides: [data.train_tasks.r2r=0, data.train_tasks.objnav=0]
    zero_shot: [r2r, objnav]
    paper: [[17.55, 6.22, 42, 32], [17.91, 6.56, 41, 32], [10.46, 5.91, 43, 23]]
  - id: objnav
    label: "MP3D"
    overrides: [data.train_tasks.r2r=0, data.train_tasks.reverie=0]
    zero_shot: [r2r, reverie]
    paper: [[20.76, 8.55, 16, 9], [20.00, 10.11, 13, 9], [22.17, 3.67, 68, 29]]
  - id: r2r_objnav
    label: "R2R + MP3D"
    overrides: [data.train_tasks.reverie=0]
    zero_shot: [reverie]
    paper: [[14.03, 4.01, 64, 55], [15.22, 7.78, 38, 31], [25.91, 3.28, 72, 28]]
  - id: reverie_objnav
    label: "REVERIE + MP3D"
    overrides: [data.train_tasks.r2r=0]
    zero_shot: [r2r]
    paper: [[19.17, 7.13, 34, 26], [19.46, 6.24, 35, 26], [21.50, 3.29, 70, 33]]
  - id: all
    label: "R2R + REVERIE + MP3D"
    overrides: []
    reference: true
    paper: [[14.21, 4.10, 65, 54], [16.62, 6.11, 34, 27], [22.97, 3.54, 68, 27]]
figure_metrics: [sr, spl]
claims:
  - text: "Mixing in more data lowers R2R SR: R2R alone is best on R2R among the rows that train on R2R"
    best: {row: r2r, key: val_unseen/r2r/sr, among: [r2r, r2r_objnav, all]}
  - text: "Adding ObjectNav data lowers REVERIE SR (REVERIE alone beats REVERIE + MP3D and all three)"
    better: {row: reverie, than: [reverie_objnav, all], key: val_unseen/reverie/sr}
  - text: "REVERIE + MP3D is even below the zero-shot REVERIE SR of the R2R-only model"
    better: {row: r2r, than: [reverie_objnav], key: val_unseen/reverie/sr}
  - text: "Fine-grained R2R data helps ObjectNav: R2R + MP3D beats MP3D alone on ObjectNav SR"
    better: {row: r2r_objnav, than: [objnav], key: val_unseen/objnav/sr}
  - text: "A model trained only on ObjectNav is worst on the language-heavy tasks (R2R and REVERIE SR)"
    worst: {row: objnav, keys: [val_unseen/r2r/sr, val_unseen/reverie/sr]}
  - text: "Fine-grained language transfers: zero-shot on REVERIE, the R2R-only model beats the ObjectNav-only model"
    better: {row: r2r, than: [objnav], key: val_unseen/reverie/sr}
