"""Each reader on a small hand-written file in the real on-disk format, and on malformed or foreign files."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import pytest

from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes, reverie_obj2vps
from samenav.data.tokenizer import default_tokenizer
from samenav.sim.graph import Connectivity

SCAN = "scanA"
VPS = [f"v{i}" for i in range(8)]  # a straight corridor along +y, 2 m apart, camera 1.5 m above the floor


def _write_connectivity(root: Path) -> None:
    conn = root / "R2R" / "connectivity"
    conn.mkdir(parents=True)
    n = len(VPS)
    entries = []
    for i, vp in enumerate(VPS):
        pose = [1.0, 0, 0, 0.0, 0, 1.0, 0, 2.0 * i, 0, 0, 1.0, 1.5, 0, 0, 0, 1.0]
        entries.append(
            {
                "image_id": vp,
                "pose": pose,
                "height": 1.5,
                "included": True,
                "visible": [abs(i - j) <= 2 for j in range(n)],
                "unobstructed": [abs(i - j) == 1 for j in range(n)],
            }
        )
    (conn / f"{SCAN}_connectivity.json").write_text(json.dumps(entries))
    (conn / "scans.txt").write_text(f"{SCAN}\n")


@pytest.fixture()
def root(tmp_path: Path) -> Path:
    _write_connectivity(tmp_path)
    return tmp_path


@pytest.fixture()
def graphs(root: Path) -> Connectivity:
    return Connectivity.load(DataLayout(root).connectivity)


def _put(path: Path, data: object, jsonl: bool = False) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if jsonl:
        path.write_text("".join(json.dumps(x) + "\n" for x in data))  # type: ignore[union-attr]
    elif path.suffix == ".gz":
        path.write_bytes(gzip.compress(json.dumps(data).encode()))
    else:
        path.write_text(json.dumps(data, indent=2))
    return path


def r2r_record(**over: object) -> dict:
    rec = {
        "distance": 6.0,
        "scan": SCAN,
        "path_id": 7,
        "path": ["v0", "v1", "v2", "v3"],
        "heading": 1.25,
        "instructions": ["Walk down the hall.", "Go straight and stop."],
        "instr_encodings": [[101, 3328, 2091, 1996, 2534, 1012, 102], [101, 2175, 3442, 102]],
    }
    rec.update(over)
    return rec


# ------------------------------------------------------------------------------------------------ readers


def test_r2r(root: Path, graphs: Connectivity) -> None:
    _put(DataLayout(root).annotations("r2r", "val_seen"), [r2r_record()])
    eps = read_episodes("r2r", "val_seen", root, graphs=graphs)
    assert [e.instr_id for e in eps] == ["7_0", "7_1"]
    e = eps[0]
    assert (e.task, e.scan, e.start_vp, e.heading, e.path_id, e.distance) == ("r2r", SCAN, "v0", 1.25, "7", 6.0)
    assert e.path == ("v0", "v1", "v2", "v3") and e.goal_vps == ("v3",)
    assert e.instruction == "Walk down the hall." and e.instr_encoding == (101, 3328, 2091, 1996, 2534, 1012, 102)
    # DUET cuts pre-encoded ids as ids[:max_instr_len]
    assert read_episodes("r2r", "val_seen", root, max_tokens=3)[0].instr_encoding == (101, 3328, 2091)


def test_r2r_test_split_has_no_reference(root: Path, graphs: Connectivity) -> None:
    _put(DataLayout(root).annotations("r2r", "test"), [r2r_record(path=["v2"], distance=None)])
    e = read_episodes("r2r", "test", root, graphs=graphs)[0]
    assert (e.start_vp, e.path, e.goal_vps, e.distance) == ("v2", (), (), None)


def test_reverie(root: Path, graphs: Connectivity) -> None:
    layout = DataLayout(root)
    bboxes = {
        f"{SCAN}_v3": {"12": {"name": "table lamp", "visible_pos": [3, 4], "bbox2d": [[1, 2, 3, 4]]}},
        f"{SCAN}_v4": {"12": {"name": "table lamp", "visible_pos": [5], "bbox2d": [[1, 2, 3, 4]]}},
        f"{SCAN}_x9": {"12": {"name": "table lamp", "visible_pos": [5], "bbox2d": [[1, 2, 3, 4]]}},  # not navigable
        f"{SCAN}_v2": {
            "12": {"name": "table lamp", "visible_pos": [], "bbox2d": []},
            "13": {"name": "x", "visible_pos": [1]},
        },
    }
    _put(layout.path("reverie_bboxes"), bboxes)
    aug = r2r_record(id="aug9", instructions=["Find it."], instr_encodings=[[101, 2424, 102]])
    del aug["path_id"]
    _put(
        layout.annotations("reverie", "train"),
        [r2r_record(id="7_12", objId=12, instructions_l=["long 0", "long 1"]), aug],
    )
    assert reverie_obj2vps(layout.path("reverie_bboxes")) == {f"{SCAN}_12": ["v3", "v4", "x9"], f"{SCAN}_13": ["v2"]}
    eps = read_episodes("reverie", "train", layout, graphs=graphs)
    assert [e.instr_id for e in eps] == ["7_12_0", "7_12_1", "aug9_0"]
    e = eps[0]
    assert (e.obj_id, e.target, e.goal_vps, e.path_id) == ("12", "table lamp", ("v3", "v4"), "7")
    assert e.extra["instruction_l"] == "long 0"
    assert (eps[2].obj_id, eps[2].path_id, eps[2].goal_vps) == (None, "aug9", ("v3",))


def test_soon(root: Path, graphs: Connectivity) -> None:
    corners = {
        k: {"heading": 0.5, "elevation": 0.1}
        for k in ("center", "left_top", "right_top", "left_bottom", "right_bottom")
    }
    record = {
        "path_id": "p5",
        "scan": SCAN,
        "path": ["v0", "v1", "v2", "v3", "v4"],
        "instructions": [{"attribute": "a red chair", "full": "Find the red chair in the bedroom."}],
        "instr_encodings": [{"full": [101, 2424, 1996, 2417, 3242, 102]}],
        "bboxes": [
            {"image_id": "v4", "obj_name": "chair", "pseudo_label": {"idx": 2, "obj_id": 40}, "target": corners},
            {"image_id": "v5", "obj_name": "chair", "pseudo_label": None, "target": corners},
        ],
    }
    _put(DataLayout(root).annotations("soon", "val_unseen"), [record], jsonl=True)
    (e,) = read_episodes("soon", "val_unseen", root, graphs=graphs)
    assert (e.instr_id, e.heading, e.goal_vps, e.obj_id, e.target) == ("p5_0", 1.52, ("v4", "v5"), "40", "chair")
    assert e.instruction == "Find the red chair in the bedroom." and e.instr_encoding[0] == 101
    assert set(e.extra["bboxes"]) == {"v4", "v5"} and e.extra["bboxes"]["v4"]["target"]["center"]["heading"] == 0.5
    assert e.extra["obj_labels"] == {"v4": "40", "v5": None}


def cvdn_record(**over: object) -> dict:
    rec = {
        "inst_idx": 31,
        "scan": SCAN,
        "target": "plant",
        "start_pano": {"heading": 2.0, "elevation": 0.0, "pano": "v1"},
        "nav_camera": [],
        "dialog_history": [
            {"nav_idx": 0, "role": "navigator", "message": "where should i go"},
            {"nav_idx": 0, "role": "oracle", "message": "Keep going straight."},
        ],
        "nav_history": ["v0", "v1"],
        "game_idx": 3,
        "end_panos": ["v6", "v7"],
        "player_path": ["v1", "v2", "v3"],
        "planner_path": ["v1", "v2", "v3"],
    }
    rec.update(over)
    return rec


def test_cvdn(root: Path, graphs: Connectivity) -> None:
    _put(DataLayout(root).annotations("cvdn", "train"), [cvdn_record()])
    (e,) = read_episodes("cvdn", "train", root, graphs=graphs)
    assert e.instruction == (
        "The goal room contains a plant.\nQuestion: where should i go.\nAnswer: Keep going straight."
    )
    assert (e.instr_id, e.start_vp, e.heading, e.target) == ("31", "v1", 2.0, "plant")
    # the planner path stops short of the end panos: extended by the shortest path to the nearest one
    assert e.path == ("v1", "v2", "v3", "v4", "v5", "v6") and e.goal_vps == ("v6", "v7")
    assert e.extra["end_panos"] == ("v6", "v7") and e.extra["nav_history"] == ("v0", "v1")
    assert e.extra["dialog_history"][1]["role"] == "oracle" and e.extra["game_idx"] == 3
    tok = default_tokenizer()
    assert e.instr_encoding == tuple(tok.encode(e.instruction))
    short = read_episodes("cvdn", "train", root, graphs=graphs, max_tokens=6)[0].instr_encoding
    assert short == (tok.cls_id, *tok.encode(e.instruction)[-5:])  # the LAST tokens, [SEP] last


def test_cvdn_test_split_and_needs_graphs(root: Path, graphs: Connectivity) -> None:
    test_rec = cvdn_record()
    for k in ("end_panos", "player_path", "planner_path", "game_idx"):
        del test_rec[k]
    _put(DataLayout(root).annotations("cvdn", "test"), [test_rec])
    (e,) = read_episodes("cvdn", "test", root, graphs=graphs)
    assert (e.start_vp, e.path, e.goal_vps) == ("v1", (), ())
    _put(DataLayout(root).annotations("cvdn", "train"), [cvdn_record()])
    with pytest.raises(ValueError, match=r"record 0 \(id 31\).*needs the navigation graphs"):
        read_episodes("cvdn", "train", root)


def test_rxr(root: Path, graphs: Connectivity) -> None:
    base = {"annotator_id": 4, "path_id": 11, "scan": SCAN, "path": ["v0", "v2", "v1"], "heading": 0.5}
    lines = [
        {**base, "instruction_id": 100, "language": "en-US", "instruction": "Turn around, walk past the sofa."},
        {**base, "instruction_id": 101, "language": "hi-IN", "instruction": "सोफे के पास"},
        {**base, "instruction_id": 102, "language": "en-IN", "instruction": "Go. " * 300, "edit_distance": 0.2},
    ]
    _put(DataLayout(root).annotations("rxr_en", "train"), lines, jsonl=True)
    eps = read_episodes("rxr_en", "train", root, graphs=graphs)
    assert [e.instr_id for e in eps] == ["100", "102"]
    assert eps[0].path == ("v0", "v2", "v1") and eps[0].goal_vps == ("v1",) and eps[0].path_id == "11"
    assert eps[0].instr_encoding == tuple(default_tokenizer().encode("Turn around, walk past the sofa."))
    assert len(eps[1].instr_encoding) == 250 and eps[1].instr_encoding[-1] == default_tokenizer().sep_id
    assert eps[1].extra == {"language": "en-IN", "annotator_id": "4", "edit_distance": 0.2,
                            "instruction_id": "102"}


def test_rxr_without_language_takes_it_from_the_file_name(root: Path, graphs: Connectivity) -> None:
    """HAMT-era pre-encoded RxR files cut to English (``rxr_{split}_guide_enc_xlmr_en.jsonl``) carry no ``language``:
    the name says it. XLM-R ``instr_encoding`` ids are never read (the text is tokenised for BERT)."""
    hamt = {"path_id": 11, "scan": SCAN, "path": ["v0", "v2", "v1"], "heading": 0.5, "annotator_id": 4,
            "instr_encoding": [0, 6660, 7, 70, 2], "instruction": "Turn around, walk past the sofa."}  # fmt: skip
    lines = [{**hamt, "instruction_id": 100}, {**hamt, "instruction_id": 103}]
    english = _put(root / "RxR" / "rxr_train_guide_enc_xlmr_en.jsonl", lines, jsonl=True)
    eps = read_episodes("rxr_en", "train", root, annotations=english, graphs=graphs)
    assert [e.instr_id for e in eps] == ["100", "103"] and eps[0].extra["language"] == "en"
    assert eps[0].instr_encoding == tuple(default_tokenizer().encode(hamt["instruction"]))
    hindi = _put(root / "RxR" / "rxr_train_guide_enc_xlmr_hi.jsonl", lines, jsonl=True)
    assert read_episodes("rxr_en", "train", root, annotations=hindi, graphs=graphs) == []
    tagged = _put(root / "RxR" / "rxr_train_guide_en-IN.jsonl", [{**lines[0], "language": "hi-IN"}], jsonl=True)
    assert read_episodes("rxr_en", "train", root, annotations=tagged) == []  # a record's own tag wins
    mixed = _put(root / "RxR" / "rxr_train_guide_enc_xlmr.jsonl", lines, jsonl=True)  # multilingual: must tag
    with pytest.raises(ValueError, match=r"rxr_train_guide_enc_xlmr.jsonl: record at line 1 \(id 100\), field "
                                         r"'language'.*or a file name that names the one language"):  # fmt: skip
        read_episodes("rxr_en", "train", root, annotations=mixed)
    layout = DataLayout.preset("duet", root, rxr_en="RxR/rxr_{split}_guide_enc_xlmr_en.jsonl")  # the override
    assert [e.instr_id for e in read_episodes("rxr_en", "train", layout)] == ["100", "103"]


def _objnav_scene(demo: list[str]) -> list:
    key = f"{SCAN}.glb_chest_of_drawers"
    goals = {key: [{"object_id": 1}, {"all_observation_viewpoint_ids": ["v5", "v2"]}]}
    episode = {"episode_id": 3, "scene_id": f"mp3d/{SCAN}/{SCAN}.glb", "goals_key": key, "path": demo}
    short = {**episode, "episode_id": 4, "path": ["v0", "v1", "v2"], "object_category": "chest_of_drawers"}
    return [goals, episode, short]


def test_objnav(root: Path, graphs: Connectivity) -> None:
    layout = DataLayout(root)
    long_demo = ["v0", "v1"] * 13 + ["v0"]  # 27 viewpoints: too long for training
    _put(layout.annotations("objnav", "train") / f"{SCAN}.json", _objnav_scene(long_demo))
    eps = read_episodes("objnav", "train", layout, graphs=graphs)
    assert [e.instr_id for e in eps] == [f"{SCAN}_3", f"{SCAN}_4"]
    e = eps[0]
    assert e.path == ("v0", "v1", "v2") and e.goal_vps == ("v5", "v2") and e.target == "chest_of_drawers"
    assert e.extra["demo_path"] == tuple(long_demo) and e.heading == 0.0
    assert e.instruction == "chest of drawers" and e.instr_encoding == tuple(
        default_tokenizer().encode("chest of drawers")
    )
    with pytest.raises(ValueError, match="needs the navigation graphs"):
        read_episodes("objnav", "train", layout)
    _put(layout.annotations("objnav", "val_seen") / f"{SCAN}.json", _objnav_scene(long_demo))
    assert read_episodes("objnav", "val_seen", layout)[0].path == tuple(long_demo)  # evaluation keeps the demo


def test_r2r_ce(root: Path, graphs: Connectivity) -> None:
    theta = -math.pi / 2  # Habitat yaw -90 deg (turned right) = MatterSim heading +90 deg
    episode = {
        "episode_id": 17,
        "trajectory_id": 7,
        "scene_id": f"mp3d/{SCAN}/{SCAN}.glb",
        "start_position": [0.02, 0.0, -0.1],  # habitat (x, y up, z) of v0's floor point (mp3d (0, 0, 0))
        "start_rotation": [0.0, math.sin(theta / 2), 0.0, math.cos(theta / 2)],
        "info": {"geodesic_distance": 6.1},
        "goals": [{"position": [0.0, 0.0, -6.0], "radius": 3.0}],
        "instruction": {"instruction_text": "Walk forward and stop.", "instruction_tokens": [5, 6, 7]},
        "reference_path": [[0.02, 0.0, -0.1], [0.0, 0.0, -2.1], [0.0, 0.0, -2.0], [0.0, 0.0, -4.0], [0.0, 0.0, -6.0]],
    }
    _put(DataLayout(root).annotations("r2r_ce", "val_unseen"), {"episodes": [episode], "instruction_vocab": {}})
    for g in (graphs, None):
        (e,) = read_episodes("r2r_ce", "val_unseen", root, graphs=g)
        assert (e.instr_id, e.path_id, e.scan, e.distance) == ("17", "7", SCAN, 6.1)
        assert e.heading == pytest.approx(math.pi / 2)
        assert e.start_vp == "v0" and e.path == ("v0", "v1", "v2", "v3") and e.goal_vps == ("v3",)
        assert e.extra["start_position"] == (0.02, 0.0, -0.1) and len(e.extra["reference_path"]) == 5
        assert e.instr_encoding == tuple(default_tokenizer().encode("Walk forward and stop."))


def test_scalevln(root: Path, graphs: Connectivity) -> None:
    layout = DataLayout(root)
    lines = [
        {
            "instr_id": "hm3d_1_0",
            "scan": SCAN,
            "path": ["v3", "v2"],
            "heading": 0.3,
            "instr_encoding": [101, 2175, 102],
        },
        {
            "instr_id": 5,
            "scan": SCAN,
            "path": ["v0", "v1"],
            "instr_encoding": [101, 2424, 102],
            "pos_vps": ["v1", "v2"],
            "instruction": "Find it",
        },
    ]
    _put(layout.annotations("scalevln", "train"), lines, jsonl=True)
    a, b = read_episodes("scalevln", "train", layout, graphs=graphs)
    assert (a.instr_id, a.heading, a.goal_vps, a.instruction) == ("hm3d_1_0", 0.3, ("v2",), "go")
    assert (b.instr_id, b.heading, b.goal_vps, b.instruction) == ("5", 0.0, ("v1", "v2"), "Find it")
    aug = _put(root / "aug.json", [r2r_record(instr_ids=["x_0", "x_1"])])
    assert [e.instr_id for e in read_episodes("scalevln", "train", layout, annotations=aug)] == ["x_0", "x_1"]


# ------------------------------------------------------------------------------------------------ bad input

DELETE = object()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"scan": DELETE}, r"record 0 \(id 7\), field 'scan': expected string, missing"),
        ({"scan": None}, r"record 0 \(id 7\), field 'scan': expected string, got null"),
        ({"path_id": [1]}, r"record 0, field 'path_id': expected id \(string or integer\), got a list of 1"),
        ({"path": ["v0", 3]}, r"field 'path\[1\]': expected string, got 3"),
        ({"heading": "north"}, r"field 'heading': expected number, got \"north\""),
        ({"instr_encodings": [[101, 102]]}, r"field 'instr_encodings': expected one encoding per instruction \(2\)"),
        ({"scan": "nowhere"}, r"field 'scan': scan 'nowhere' has no connectivity graph"),
        ({"path": ["v0", "v9"]}, r"field 'path': viewpoint 'v9' is not in the connectivity of scan 'scanA'"),
    ],
)
def test_r2r_malformed(root: Path, graphs: Connectivity, change: dict, message: str) -> None:
    rec = {k: v for k, v in r2r_record(**change).items() if v is not DELETE}
    path = _put(root / "R2R_bad.json", [rec])
    with pytest.raises(ValueError, match=message) as err:
        read_episodes("r2r", "train", root, annotations=path, graphs=graphs)
    assert str(path) in str(err.value)


def test_foreign_files(root: Path) -> None:
    r2r = _put(root / "R2R_train_enc.json", [r2r_record()])
    with pytest.raises(ValueError, match=r"R2R_train_enc.json: line 1 is not a JSON object.*JSON lines"):
        read_episodes("soon", "train", root, annotations=r2r)  # pretty-printed JSON list as JSON lines
    one_line = root / "one_line.jsonl"
    one_line.write_text(json.dumps([r2r_record()]))
    with pytest.raises(ValueError, match=r"one_line.jsonl: record at line 1: expected a JSON object, got a list of 1"):
        read_episodes("rxr_en", "train", root, annotations=one_line)
    soon_like = _put(root / "soon.jsonl", [{"path_id": 1}, {"path_id": 2}], jsonl=True)
    with pytest.raises(ValueError, match=r"soon.jsonl: not valid JSON.*looks like JSON lines"):
        read_episodes("r2r", "train", root, annotations=soon_like)
    with pytest.raises(ValueError, match=r"expected a VLN-CE dataset object with an 'episodes' list"):
        read_episodes("r2r_ce", "train", root, annotations=r2r)
    soon_rec = {"path_id": 1, "scan": SCAN, "path": ["v0", "v1"], "instructions": ["a plain string"], "bboxes": []}
    soon_file = _put(root / "soon2.jsonl", [soon_rec], jsonl=True)
    with pytest.raises(ValueError, match=r"record at line 1 \(id 1\), field 'bboxes': expected at least one target"):
        read_episodes("soon", "train", root, annotations=soon_file)
    soon_rec["bboxes"] = [{"image_id": "v1", "target": {"center": {}}}]
    _put(soon_file, [soon_rec], jsonl=True)
    with pytest.raises(ValueError, match=r"field 'instructions\[0\]': expected object, got \"a plain string\""):
        read_episodes("soon", "train", root, annotations=soon_file)


def test_other_errors(root: Path, graphs: Connectivity) -> None:
    with pytest.raises(ValueError, match=r"unknown task 'vln'; valid tasks: r2r, rxr_en, reverie"):
        read_episodes("vln", "train", root)
    with pytest.raises(FileNotFoundError, match=r"R2R_val_seen_enc.json"):
        read_episodes("r2r", "val_seen", root)
    bad_role = cvdn_record(
        dialog_history=[{"nav_idx": 0, "role": "navigator", "message": "hi"}, {"role": "bot", "message": "x"}]
    )
    path = _put(root / "cvdn.json", [bad_role])
    with pytest.raises(
        ValueError, match=r"field 'dialog_history\[1\].role': expected 'navigator' or 'oracle', got \"bot\""
    ):
        read_episodes("cvdn", "train", root, annotations=path, graphs=graphs)
    no_pano = cvdn_record(start_pano={"heading": 0.0})
    _put(path, [no_pano])
    with pytest.raises(ValueError, match=r"field 'start_pano.pano': expected string, missing"):
        read_episodes("cvdn", "train", root, annotations=path, graphs=graphs)
    layout = DataLayout(root)
    _put(layout.path("reverie_bboxes"), {f"{SCAN}_v3": {"12": {"name": "lamp", "visible_pos": [1]}}})
    _put(layout.annotations("reverie", "train"), [r2r_record(id="7_99", objId=99)])
    with pytest.raises(ValueError, match=r"field 'objId': object 'scanA_99' is visible from no viewpoint"):
        read_episodes("reverie", "train", layout)
    _put(
        layout.annotations("objnav", "train") / "s.json",
        [{}, {"episode_id": 1, "scene_id": "mp3d/zz/zz.glb", "goals_key": "k", "path": []}],
    )
    with pytest.raises(
        ValueError, match=r"s.json: record 1 \(id 1\), field 'goals_key': expected a key of the scene's goal table"
    ):
        read_episodes("objnav", "train", layout, graphs=graphs)
