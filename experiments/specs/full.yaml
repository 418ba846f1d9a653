# Supplementary Table (tab:full): the SAME checkpoint of Table 4 on every VLN benchmark, all metrics.
# One row per benchmark; columns read `<split>/<row task>/<metric>` from the `main` table's SAME runs.
id: full
title: "Supplementary: full results of SAME on all VLN benchmarks"
paper_label: tab:full
row_header: "Benchmark"
experiment: main
notes:
  - "Every row is the `main` table's SAME run (the paper reports the Table 4 checkpoint); nothing is trained for this table."
  - "'--' in the paper (metric not reported by the benchmark or leaderboard) is shown as '-'. 'Test Unseen' is the procedural world's test split, scored locally."
groups:
  - {label: "Val Unseen", split: val_unseen, task: "{task}", metrics: [tl, ne, ndtw, sr, spl]}
  - {label: "Test Unseen", split: test, task: "{task}", metrics: [tl, ne, gp, sr, spl]}
rows:
  - id: r2r
    label: "R2R"
    task: r2r
    reuse: main/same
    paper: [[13.65, 2.73, 71.05, 76.25, 66.16], [14.80, 3.03, null, 73.92, 64.41]]
  - id: rxr_en
    label: "RxR-EN"
    task: rxr_en
    reuse: main/same
    paper: [[22.69, 6.53, 51.20, 50.52, 42.19], [null, null, null, null, null]]
  - id: reverie
    label: "REVERIE"
    task: reverie
    reuse: main/same
    paper: [[18.87, 5.18, 48.54, 46.35, 36.12], [19.47, null, null, 48.60, 37.10]]
  - id: soon
    label: "SOON"
    task: soon
    reuse: main/same
    paper: [[34.42, 8.12, null, 36.11, 25.42], [37.99, null, null, 38.18, 27.11]]
  - id: cvdn
    label: "CVDN"
    task: cvdn
    reuse: main/same
    paper: [[30.90, 12.72, null, 24.48, 17.23], [null, null, 7.07, 18.15, 12.18]]
