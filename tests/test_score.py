"""``python -m samenav.score`` end to end: hand-made DUET-style data roots in tmp_path, one JSON of metrics out.

The house (as tests/metrics/conftest.py): A(0,0) B(0,3) C(4,3) D(4,6) E(4,10) F(-4,3), edges A-B 3, B-C 4, C-D 3,
D-E 4, B-F 4; distances d(A,C) 7, d(A,D) 10, d(A,E) 14, d(A,F) 7, d(C,F) 8.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from samenav.data.layout import DataLayout
from samenav.metrics.evaluate import SubmissionError
from samenav.score import main
from samenav.sim.graph import connectivity_records

POSITIONS = {"A": (0, 0, 0), "B": (0, 3, 0), "C": (4, 3, 0), "D": (4, 6, 0), "E": (4, 10, 0), "F": (-4, 3, 0)}
EDGES = [("A", "B"), ("B", "C"), ("C", "D"), ("D", "E"), ("B", "F")]
TAU = 2 * math.pi


def put(path: Path, data: object, jsonl: bool = False) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(json.dumps(x) for x in data) if jsonl else json.dumps(data))
    return path


def write_connectivity(directory: Path) -> None:
    vps = list(POSITIONS)
    adj = np.zeros((len(vps), len(vps)), bool)
    for a, b in EDGES:
        adj[vps.index(a), vps.index(b)] = adj[vps.index(b), vps.index(a)] = True
    put(directory / "house_connectivity.json", connectivity_records(vps, np.array(list(POSITIONS.values())), adj))
    (directory / "scans.txt").write_text("house\n")


def traj(path: str) -> list[list]:
    return [[vp, 0.0, 0.0] for vp in path]


def soon_target(centre: float) -> dict:
    corners = {
        "left_top": (-0.2, 0.1),
        "right_top": (0.2, 0.1),
        "right_bottom": (0.2, -0.1),
        "left_bottom": (-0.2, -0.1),
    }
    target = {k: {"heading": centre + dh, "elevation": de} for k, (dh, de) in corners.items()}
    return {**target, "center": {"heading": centre, "elevation": 0.0}}


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """A data root with one val_unseen file per task, laid out as DataLayout documents."""
    layout = DataLayout(tmp_path / "datasets")
    write_connectivity(layout.connectivity)
    enc = [101, 2175, 102]
    put(layout.annotations("r2r", "val_unseen"), [{
        "distance": 10.0, "scan": "house", "path_id": 1, "path": list("ABCD"), "heading": 0.0,
        "instructions": ["walk to d"] * 3, "instr_encodings": [enc] * 3,
    }])  # fmt: skip
    put(layout.annotations("rxr_en", "val_unseen"), [{
        "instruction_id": 100, "annotator_id": 1, "language": "en-US", "path_id": 5, "scan": "house",
        "path": list("ABFBCD"), "heading": 0.0, "instruction": "go to f, come back and walk to d",
    }], jsonl=True)  # fmt: skip
    put(layout.annotations("reverie", "val_unseen"), [{
        "distance": 7.0, "scan": "house", "path_id": 5, "id": "5_7", "objId": 7, "path": list("ABC"), "heading": 0.0,
        "instructions": ["find the lamp", "the lamp"], "instr_encodings": [enc, enc],
    }])  # fmt: skip
    seen = {"name": "lamp", "visible_pos": [3], "bbox2d": [[0, 0, 5, 5]]}
    put(layout.path("reverie_bboxes"), {
        "house_C": {"7": seen}, "house_D": {"7": seen, "8": seen}, "house_A": {"7": {**seen, "visible_pos": []}},
    })  # fmt: skip
    put(layout.annotations("soon", "val_unseen"), [{
        "path_id": 9, "scan": "house", "path": list("ABCD"),
        "instructions": [{"full": "find the red chair"}], "instr_encodings": [{"full": enc}],
        "bboxes": [{"image_id": vp, "obj_name": "chair", "pseudo_label": {"idx": 0, "obj_id": 3},
                    "target": soon_target(1.0)} for vp in "DF"],
    }], jsonl=True)  # fmt: skip
    put(layout.annotations("cvdn", "val_unseen"), [{
        "inst_idx": k, "scan": "house", "target": "plant", "nav_camera": [],
        "start_pano": {"heading": 0.0, "elevation": 0.0, "pano": "A"},
        "dialog_history": [{"nav_idx": 0, "role": "navigator", "message": "where?"}],
        "nav_history": ["A"], "end_panos": ["D", "E"], "planner_path": list("ABCD"), "player_path": list("ABCD"),
    } for k in (0, 1)])  # fmt: skip
    key = "house.glb_plant"
    put(layout.annotations("objnav", "val_unseen") / "house.json", [
        {key: [{"object_id": 1}, {"all_observation_viewpoint_ids": ["E", "F"]}]},
        {"episode_id": 1, "scene_id": "mp3d/house/house.glb", "goals_key": key, "path": list("ABCDE")},
    ])  # fmt: skip
    return layout.root


def score(root: Path, task: str, preds: list, capsys, *extra: str, where: Path | None = None) -> dict:
    path = put((where or root.parent) / f"{task}_preds.json", preds)
    rc = main(["--data-dir", str(root), "--task", task, "--split", "val_unseen", "--preds", str(path), *extra])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def approx(expected: dict) -> dict:
    return {k: pytest.approx(v, abs=1e-9) for k, v in expected.items()}


def test_r2r(root, capsys):
    # 1_0 detours to F (TL 18, SPL 10/18, nDTW e^(-4/12), CLS 10/18); 1_1 stops 3 m short; 1_2 is missing
    preds = [{"instr_id": "1_0", "trajectory": traj("ABFBCD")}, {"instr_id": "1_1", "trajectory": traj("ABC")}]
    cov = (3 + math.exp(-1)) / 4
    cls_1 = cov * 10 * cov / (10 * cov + abs(10 * cov - 7))
    assert score(root, "r2r", preds, capsys) == approx({
        "tl": 25 / 3, "ne": 13 / 3, "sr": 100 / 3, "osr": 100 / 3, "spl": 100 * (10 / 18) / 3,
        "ndtw": 100 * (math.exp(-1 / 3) + math.exp(-1 / 4)) / 3, "sdtw": 100 * math.exp(-1 / 3) / 3,
        "cls": 100 * (10 / 18 + cls_1) / 3, "num_episodes": 3, "missing": 1,
    })  # fmt: skip


def test_r2r_accepts_duets_per_step_segments(root, capsys):
    preds = [{"instr_id": f"1_{j}", "trajectory": [["A"], ["B", "C"], ["D"]]} for j in range(3)]
    scores = score(root, "r2r", preds, capsys, "--spl-length", "shortest")
    assert (scores["sr"], scores["spl"], scores["tl"], scores["missing"]) == (100.0, 100.0, 10.0, 0)


def test_rxr_accepts_hamt_duet_keys_and_says_which(root, capsys):
    # the episode is instruction 100 of path 5: VLN-HAMT / DUET result files key it "5_100", RxR's own files "100"
    preds = [{"instr_id": "5_100", "trajectory": traj("ABCDED")}]
    path = put(root.parent / "hamt_preds.json", preds)
    args = ["--data-dir", str(root), "--task", "rxr_en", "--split", "val_unseen", "--preds", str(path)]
    assert main(args) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["missing"] == 0 and json.loads(out)["sr"] == 100.0
    assert "keyed by {path_id}_{instruction_id}, as VLN-HAMT / DUET result files" in err
    put(path, [{"instr_id": "100", "trajectory": traj("ABCDED")}])
    assert main(args) == 0
    assert "keyed by samenav's instr_id" in capsys.readouterr().err


def test_rxr_key_forms_ambiguous_or_mixed():
    from samenav.data.episode import Episode
    from samenav.metrics.evaluate import match_rxr_ids

    def rxr(instr_id: str, path_id: str, rxr_id: str | None) -> Episode:
        return Episode(task="rxr_en", instr_id=instr_id, scan="house", start_vp="A", heading=0.0, instruction="go",
                       instr_encoding=(101, 102), path=("A", "B"), goal_vps=("B",), path_id=path_id,
                       extra={"instruction_id": rxr_id})  # fmt: skip

    # SAME-keyed episodes "{path_id}_{k}" beside RxR ids: "5_7" is episode 5_7 natively, and path 5 / instruction 7
    episodes = [rxr("5_7", "5", "3"), rxr("5_3", "5", "7")]
    with pytest.raises(SubmissionError, match=r"'5_7' is ambiguous: as samenav's instr_id it is episode '5_7', as "
                                              r"\{path_id\}_\{instruction_id\}.* episode '5_3'"):
        match_rxr_ids([{"instr_id": "5_7"}, {"instr_id": "5_3"}], episodes)
    with pytest.raises(SubmissionError, match="mix forms"):
        match_rxr_ids([{"instr_id": "5_3"}, {"instr_id": "9"}], [rxr("5_7", "5", "3"), rxr("9", "8", "9")])
    renamed, form = match_rxr_ids([{"instr_id": "8_9", "trajectory": []}], [rxr("9", "8", "9")])
    assert form == "path_id_instruction_id" and renamed == [{"instr_id": "9", "trajectory": []}]


def test_rxr_spl_switch(root, capsys):
    # reference A B F B C D (PL 18, d(A, D) 10), the agent walks A B C D E D (TL 18) and ends at D
    preds = [{"instr_id": "100", "trajectory": traj("ABCDED")}]
    assert score(root, "rxr_en", preds, capsys)["spl"] == pytest.approx(100.0)
    assert score(root, "rxr_en", preds, capsys, "--spl-length", "shortest")["spl"] == pytest.approx(100 * 10 / 18)


def test_reverie_with_bboxes(root, capsys):
    # object 7 is visible from C and D (not from A: empty visible_pos); reference A B C (7 m)
    preds = [
        {"instr_id": "5_7_0", "trajectory": traj("ABCD"), "predObjId": 7},
        {"instr_id": "5_7_1", "trajectory": traj("ABF"), "predObjId": "7"},
    ]
    # NE / nDTW / SDTW / CLS against the reference (tests/metrics/test_evaluate.py works the same two cases out)
    cov = (2 + math.exp(-4 / 3)) / 3
    cls_1 = cov * (7 * cov) / (7 * cov + abs(7 * cov - 7))
    expected = {"tl": 8.5, "ne": 5.5, "sr": 50.0, "osr": 50.0, "spl": 35.0,
                "ndtw": 100 * (math.exp(-1 / 3) + math.exp(-8 / 9)) / 2, "sdtw": 100 * math.exp(-1 / 3) / 2,
                "cls": 100 * (7 / 10 + cls_1) / 2, "rgs": 100.0, "rgspl": 85.0, "num_episodes": 2}  # fmt: skip
    assert score(root, "reverie", preds, capsys) == approx({**expected, "missing": 0})
    # --bboxes overrides the layout's file: now only D sees the object, C does not
    other = put(root.parent / "other_bboxes.json", {"house_D": {"7": {"name": "lamp", "visible_pos": [1]}}})
    scores = score(root, "reverie", preds, capsys, "--bboxes", str(other))
    assert (scores["sr"], scores["spl"]) == (50.0, 35.0)
    preds[0]["trajectory"] = traj("ABC")  # stops at C: a success with the layout's file only
    assert score(root, "reverie", preds, capsys)["sr"] == 50.0
    assert score(root, "reverie", preds, capsys, "--bboxes", str(other))["sr"] == 0.0


def test_soon_detection(root, capsys):
    # ends at F (a bbox viewpoint, so the goal): SPL's L = d(A, F) = 7, TL 15; the direction is inside the box
    direction = {"obj_heading": [1.05 / TAU], "obj_elevation": [(0.02 + math.pi) / TAU]}
    preds = [{"instr_id": "9_0", "trajectory": {"path": [["A"], ["B"], ["C"], ["B"], ["F"]], **direction}}]
    assert score(root, "soon", preds, capsys) == approx({
        "tl": 15.0, "ne": 0.0, "sr": 100.0, "osr": 0.0, "spl": 100 * 7 / 15, "gp": 7.0, "det_sr": 100.0,
        "det_spl": 100 * 7 / 15, "num_episodes": 1, "missing": 0,
    })  # fmt: skip


def test_cvdn_goal_progress(root, capsys):
    preds = [{"instr_id": "0", "trajectory": traj("ABC")}, {"instr_id": "1", "trajectory": traj("ABF")}]
    # d(A, nearest end pano) = 10: progress 10 - 3 and 10 - 11; neither stops at an end pano; NE to the planner
    # path's end D: 3 and 11
    assert score(root, "cvdn", preds, capsys) == approx({
        "tl": 7.0, "ne": 7.0, "sr": 0.0, "osr": 0.0, "spl": 0.0, "gp": 3.0, "num_episodes": 2, "missing": 0,
    })  # fmt: skip


def test_objnav(root, capsys):
    scores = score(root, "objnav", [{"instr_id": "house_1", "trajectory": traj("ABF")}], capsys)
    # F sees an instance: NE 0, SPL 14 / max(7, 14); nDTW against the demonstration A B C D E: DTW 26
    assert (scores["ne"], scores["sr"], scores["spl"]) == (0.0, 100.0, 100.0)
    assert scores["ndtw"] == pytest.approx(100 * math.exp(-26 / 15))


def test_overrides_for_annotations_and_connectivity(root, tmp_path, capsys):
    elsewhere = tmp_path / "conn"
    write_connectivity(elsewhere)
    ann = put(tmp_path / "mine.json", [{
        "scan": "house", "path_id": 2, "path": list("ABF"), "heading": 0.0,
        "instructions": ["go to f"], "instr_encodings": [[101, 102]],
    }])  # fmt: skip
    preds = [{"instr_id": "2_0", "trajectory": traj("ABF")}]
    scores = score(root / "nowhere", "r2r", preds, capsys, "--annotations", str(ann), "--connectivity", str(elsewhere))
    assert (scores["sr"], scores["tl"], scores["num_episodes"]) == (100.0, 7.0, 1)


def test_module_entry_point(root, tmp_path):
    preds = put(tmp_path / "p.json", [{"instr_id": "1_0", "trajectory": traj("ABCD")}])
    cmd = [sys.executable, "-m", "samenav.score", "--data-dir", str(root), "--task", "r2r", "--split", "val_unseen",
           "--preds", str(preds)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    scores = json.loads(done.stdout)
    assert (scores["sr"], scores["missing"]) == (pytest.approx(100 / 3), 2)


@pytest.mark.parametrize(
    ("preds", "message"),
    [
        ([{"instr_id": "1_0", "trajectory": traj("ABQ")}],
         r"prediction 1_0: field 'trajectory': step 2: viewpoint 'Q' is not in scan house"),
        ([{"instr_id": "1_0", "trajectory": traj("ABD")}],
         r"prediction 1_0: field 'trajectory': step 2: 'B' -> 'D' is not an edge of scan house \(non-adjacent jump\)"),
        ([{"instr_id": "7_0", "trajectory": traj("AB")}], r"prediction 0: unknown instr_id '7_0'"),
        ([{"instr_id": "1_0", "trajectory": traj("AB")}, {"instr_id": "1_0", "trajectory": traj("A")}],
         r"prediction 1: duplicated instr_id '1_0' \(also prediction 0\)"),
        ([{"instr_id": "1_0"}], r"prediction 0: missing field 'trajectory'"),
        ({"instr_id": "1_0"}, r"expected a JSON list"),
    ],
)  # fmt: skip
def test_bad_submissions_exit_2_naming_file_entry_and_field(root, capsys, preds, message):
    path = put(root.parent / "bad.json", preds)
    rc = main(["--data-dir", str(root), "--task", "r2r", "--split", "val_unseen", "--preds", str(path)])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert err.startswith(f"error: {path}: ")
    assert err.count("\n") == 1 and re.search(message, err)


def test_bad_data_roots(root, tmp_path, capsys):
    preds = put(tmp_path / "p.json", [])
    base = ["--task", "r2r", "--preds", str(preds)]
    assert main(["--data-dir", str(tmp_path / "none"), "--split", "val_unseen", *base]) == 2
    assert "connectivity directory not found" in capsys.readouterr().err
    assert main(["--data-dir", str(root), "--split", "val_seen", *base]) == 2
    assert "R2R_val_seen_enc.json" in capsys.readouterr().err
    assert main(["--data-dir", str(root), "--split", "val_unseen", "--preds", str(tmp_path / "x.json"), "--task",
                 "r2r"]) == 2  # fmt: skip
    assert "x.json: predictions file not found" in capsys.readouterr().err
    assert main(["--data-dir", str(root), "--split", "val_unseen", "--bboxes", "b.json", *base]) == 2
    assert "--bboxes only applies to --task reverie" in capsys.readouterr().err


@pytest.mark.parametrize("task", ["r2r", "rxr_en", "reverie", "soon", "cvdn", "objnav"])
def test_generated_world_reference_paths_score_perfectly(tiny_world, tmp_path, capsys, task):
    """On the procedural world's files, following the reference path is a perfect episode; no prediction fails."""
    from samenav.data.readers import read_episodes
    from samenav.sim.graph import Connectivity

    layout = DataLayout(tiny_world)
    episodes = read_episodes(task, "val_unseen", layout, graphs=Connectivity.load(layout.connectivity))
    assert episodes
    preds = []
    for e in episodes:
        entry: dict = {"instr_id": e.instr_id, "trajectory": [[vp, 0.0, 0.0] for vp in e.path]}
        if task == "reverie":
            entry["predObjId"] = e.obj_id
        if task == "soon":
            centre = e.extra["bboxes"][e.path[-1]]["target"]["center"]
            entry["pred_obj_direction"] = [centre["heading"] % TAU / TAU, (centre["elevation"] + math.pi) / TAU]
        preds.append(entry)
    perfect = score(tiny_world, task, preds, capsys, where=tmp_path)
    rates = {"rgs", "rgspl", "det_sr", "det_spl"} if task in ("reverie", "soon") else set()
    for key in ("sr", "osr", "spl", "ndtw", "sdtw", "cls", *rates):
        if key in perfect:
            assert perfect[key] == pytest.approx(100.0), key
    assert perfect["missing"] == 0 and perfect["num_episodes"] == len(episodes)
    assert perfect.get("ne", 0.0) == 0.0
    nothing = score(tiny_world, task, [], capsys, where=tmp_path)
    assert nothing["missing"] == len(episodes) and nothing["sr"] == 0.0 and nothing["tl"] == 0.0
