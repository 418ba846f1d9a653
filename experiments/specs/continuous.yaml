# Table 5 (tab:continuous): zero-shot transfer of the Table 4 SAME checkpoint to the continuous environment.
id: continuous
title: "Table 5: continuous environment (zero-shot)"
paper_label: tab:continuous
row_header: "Method"
experiment: continuous
notes:
  - "SAME is the Table 4 checkpoint evaluated zero-shot in the continuous environment through a waypoint predictor (gray in the paper, italic here); its numbers are read from the `main` table's SAME runs."
  - "What differs from the paper's setting: the houses are samenav's procedural ones rebuilt in continuous space (walls, doors, stair pads), not MP3D meshes in Habitat; the agent sees the stored panorama of the nearest viewpoint in sight, not images rendered at its position; candidates come from the ray-cast waypoint predictor (the learned one scored lower R2R-CE SR in docs/continuous.md), not Hong et al.'s RGB-D predictor."
  - "ObjectNav-CE follows Habitat's ObjectNav rule: STOP within 0.1 m of a view point of a goal instance (view points: free points within 1 m of an instance that see it), at most 500 low-level actions, SPL on free-space geodesics; its episodes are generated for the procedural houses (docs/continuous.md)."
  - "Runs recorded before objnav_ce existed hold no val_unseen/objnav_ce/* keys: their ObjectNav cells read n/a."
  - "The other rows are published numbers, never run."
groups:
  - label: "R2R-CE (Val unseen)"
    split: val_unseen
    task: r2r_ce
    metrics: [ne, sr, spl]
  - label: "MP3D ObjectNav, continuous (Val)"
    split: val_unseen
    task: objnav_ce
    metrics: [sr, spl]
rows:
  - id: navid
    label: "NaVid"
    paper_only: true
    paper: [[5.47, 37, 36], [null, null]]
  - id: scalevln
    label: "ScaleVLN"
    paper_only: true
    paper: [[4.80, 55, 51], [null, null]]
  - id: etpnav
    label: "ETPNav"
    paper_only: true
    paper: [[4.71, 57, 49], [null, null]]
  - id: bevbert
    label: "BEVBert"
    paper_only: true
    paper: [[4.57, 59, 50], [null, null]]
  - id: semexp
    label: "SemExp"
    paper_only: true
    paper: [[null, null, null], [28, 11]]
  - id: poni
    label: "PONI"
    paper_only: true
    paper: [[null, null, null], [32, 12]]
  - id: habitat_web
    label: "Habitat-Web"
    paper_only: true
    paper: [[null, null, null], [35, 10]]
  - id: same
    label: "SAME (zero-shot)"
    reuse: main/same
    reference: true
    zero_shot: [r2r_ce, objnav_ce]
    paper: [[5.31, 47, 38], [43, 21]]
claims:
  - text: "Zero-shot SAME surpasses Habitat-Web (imitation on ObjectNav demonstrations) on continuous ObjectNav SR and SPL"
    better: {row: same, than: [habitat_web], keys: [val_unseen/objnav_ce/sr, val_unseen/objnav_ce/spl]}
