"""evaluate(): per-task scores of whole submissions on the hand-worked house (tests/metrics/conftest.py).

Distances used below: d(A,B) 3, d(A,C) 7, d(A,D) 10, d(A,E) 14, d(A,F) 7, d(B,D) 7, d(C,F) 8, d(D,F) 11, d(E,F) 15.
"""

from __future__ import annotations

import math

import pytest

from samenav.data.episode import Episode
from samenav.metrics import METRIC_KEYS, SubmissionError, evaluate, score_predictions

E = math.exp


def ep(task: str, instr_id: str, path: str, goals: str = "", **kw) -> Episode:
    """An episode whose reference path / goal viewpoints are spelled as letters: ep("r2r", "1_0", "ABCD")."""
    return Episode(task=task, instr_id=instr_id, scan="house", start_vp=path[0], heading=0.0, instruction="go",
                   instr_encoding=(101, 102), path=tuple(path), goal_vps=tuple(goals or path[-1]), **kw)  # fmt: skip


def pred(instr_id: str, path: str, **kw) -> dict:
    return {"instr_id": instr_id, "trajectory": [[vp, 0.0, 0.0] for vp in path], **kw}


def approx(expected: dict) -> dict:
    return {k: pytest.approx(v, abs=1e-9) for k, v in expected.items()}


# --- R2R / RxR ------------------------------------------------------------------------------------------------


def test_r2r_scores_and_missing_predictions(graphs):
    episodes = [ep("r2r", f"1_{j}", "ABCD") for j in range(3)]
    preds = [pred("1_0", "ABFBCD"), pred("1_1", "ABC")]  # 1_2 has no prediction
    # 1_0: detour to F and back: TL 18, NE 0, SPL 10/18, DTW 4 (tests/metrics/test_navigation.py) -> nDTW e^(-4/12);
    #      CLS: every reference node visited (coverage 1), expected 10, PL(P) 18 -> 10 / (10 + 8)
    # 1_1: stops at C, exactly 3 m short: not a success (strict <), DTW 3 -> nDTW e^(-3/12);
    #      coverage (1 + 1 + 1 + e^-1) / 4, expected 10 * coverage, PL(P) 7
    cov = (3 + E(-1)) / 4
    cls_1 = cov * (10 * cov) / (10 * cov + abs(10 * cov - 7))
    # 1_2: scored as staying at A: TL 0, NE 10, every rate 0
    assert evaluate("r2r", episodes, preds, graphs) == approx({
        "tl": (18 + 7 + 0) / 3, "ne": (0 + 3 + 10) / 3, "sr": 100 / 3, "osr": 100 / 3, "spl": 100 * (10 / 18) / 3,
        "ndtw": 100 * (E(-1 / 3) + E(-1 / 4)) / 3, "sdtw": 100 * E(-1 / 3) / 3, "cls": 100 * (10 / 18 + cls_1) / 3,
        "num_episodes": 3, "missing": 1,
    })  # fmt: skip


def test_rows_keep_file_order_then_the_missing_episodes(graphs):
    episodes = [ep("r2r", f"1_{j}", "ABCD") for j in range(3)]
    rows = score_predictions("r2r", episodes, [pred("1_2", "AB"), pred("1_0", "A")], graphs)
    assert [(r["instr_id"], r["missing"]) for r in rows] == [("1_2", False), ("1_0", False), ("1_1", True)]
    assert rows[0]["tl"] == 3.0 and rows[0]["ne"] == 7.0 and rows[2]["ne"] == 10.0


def test_spl_length_switch_on_a_non_shortest_reference(graphs):
    # RxR-style reference A B F B C D: PL 18, while d(A, D) = 10; the agent walks A B C D E D (TL 18) and succeeds
    episodes = [ep("rxr_en", "100", "ABFBCD")]
    preds = [pred("100", "ABCDED")]
    assert evaluate("rxr_en", episodes, preds, graphs)["spl"] == pytest.approx(100 * 18 / 18)  # DUET: L = PL(R)
    assert evaluate("rxr_en", episodes, preds, graphs, spl_length="shortest")["spl"] == pytest.approx(100 * 10 / 18)
    with pytest.raises(ValueError, match="spl_length"):
        evaluate("rxr_en", episodes, preds, graphs, spl_length="geodesic")


def test_rxr_ndtw_and_cls_against_the_detour(graphs):
    # P = A B C against R = A B F B C (|R| 5, PL 15): DTW 4 (test_navigation.py), coverage misses only F (4 m from B)
    scores = evaluate("rxr_en", [ep("rxr_en", "7", "ABFBC")], [pred("7", "ABC")], graphs)
    cov = (4 + E(-4 / 3)) / 5
    assert scores["ndtw"] == pytest.approx(100 * E(-4 / 15))
    assert scores["cls"] == pytest.approx(100 * cov * 15 * cov / (15 * cov + abs(15 * cov - 7)))
    assert scores["sr"] == 100.0 and scores["sdtw"] == pytest.approx(100 * E(-4 / 15))  # both end at C


# --- REVERIE ---------------------------------------------------------------------------------------------------


def test_reverie_success_is_seeing_the_object_and_rgs_the_object_match(graphs):
    # object 7 is visible from C and D (obj2vps); the reference path A B C has length 7
    episodes = [ep("reverie", f"5_7_{j}", "ABC", goals="CD", obj_id="7") for j in range(4)]
    preds = [
        pred("5_7_0", "ABCD", predObjId=7),  # ends at D (sees the object), right object: TL 10
        pred("5_7_1", "ABF", predObjId="7"),  # wrong place, right id: RGS is not conditioned on success
        pred("5_7_2", "ABCDE", predObjId="8"),  # passes C and D, stops at E, wrong object: OSR only
    ]  # 5_7_3 missing
    # NE / nDTW / SDTW / CLS as the SAME release scores REVERIE: against the reference A B C (|R| 3, PL 7), NE to C.
    # 5_7_0: NE d(D,C) 3, DTW 3 -> e^(-3/9), success -> SDTW the same; coverage 1, PL(P) 10 -> CLS 7/10
    # 5_7_1: NE d(F,C) 8, DTW 8 (F against C); coverage (1 + 1 + e^(-4/3)) / 3 (C is 4 m from B), PL(P) 7
    # 5_7_2: NE d(E,C) 7, DTW 3 + 7, no success (E sees nothing) -> SDTW 0; coverage 1, PL(P) 14 -> CLS 7/14
    # 5_7_3: missing, NE d(A,C) 7, every rate 0
    cov = (2 + E(-4 / 3)) / 3
    cls_1 = cov * (7 * cov) / (7 * cov + abs(7 * cov - 7))
    assert evaluate("reverie", episodes, preds, graphs) == approx({
        "tl": (10 + 7 + 14 + 0) / 4, "ne": (3 + 8 + 7 + 7) / 4, "sr": 25.0, "osr": 50.0, "spl": 100 * (7 / 10) / 4,
        "ndtw": 100 * (E(-3 / 9) + E(-8 / 9) + E(-10 / 9)) / 4, "sdtw": 100 * E(-3 / 9) / 4,
        "cls": 100 * (7 / 10 + cls_1 + 7 / 14) / 4,
        "rgs": 50.0, "rgspl": 100 * (7 / 10 + 7 / 7) / 4, "num_episodes": 4, "missing": 1,
    })  # fmt: skip


# --- SOON ------------------------------------------------------------------------------------------------------


def soon_box(centre: float) -> dict:
    corners = {
        "left_top": (-0.2, 0.1),
        "right_top": (0.2, 0.1),
        "right_bottom": (0.2, -0.1),
        "left_bottom": (-0.2, -0.1),
    }
    target = {k: {"heading": centre + dh, "elevation": de} for k, (dh, de) in corners.items()}
    return {"target": {**target, "center": {"heading": centre, "elevation": 0.0}}}


def normalised(heading: float, elevation: float) -> dict:
    return {"pred_obj_direction": [heading / (2 * math.pi), (elevation + math.pi) / (2 * math.pi)]}


def test_soon_goal_selection_spl_and_detection(graphs):
    # the object is seen from D (the reference end) and from F; boxes centred at heading 1.0 rad
    bboxes = {"D": soon_box(1.0), "F": soon_box(1.0)}
    episodes = [ep("soon", f"9_{j}", "ABCD", goals="DF", obj_id="3", extra={"bboxes": bboxes}) for j in range(3)]
    preds = [
        # ends at F, a bbox viewpoint: it becomes the goal (NE 0, SR); SPL's L = d(A, F) = 7, TL 15 -> 7/15.
        # OSR follows the original evaluation: the visited node nearest the *reference* end D is C, d(C, F) = 8
        pred("9_0", "ABCBF", **normalised(1.05, 0.02)),  # direction inside the box: detection success
        # ends at E (no bbox): the goal stays D, NE 4; C/D visited -> OSR; GP = d(A, D) - 4 = 6
        pred("9_1", "ABCDE", **normalised(1.0, 0.0)),  # no detection away from a bbox viewpoint
        # ends at D: SR, SPL 10/10; the predicted direction misses the box
        pred("9_2", "ABCD", **normalised(1.5, 0.0)),
    ]
    scores = evaluate("soon", episodes, preds, graphs)
    assert scores == approx({
        "tl": (15 + 14 + 10) / 3, "ne": (0 + 4 + 0) / 3, "sr": 200 / 3, "osr": 200 / 3,
        "spl": 100 * (7 / 15 + 1) / 3, "gp": (7 + 6 + 10) / 3, "det_sr": 100 / 3, "det_spl": 100 * (7 / 15) / 3,
        "num_episodes": 3, "missing": 0,
    })  # fmt: skip


def test_soon_detection_accepts_duets_nested_trajectory(graphs):
    episodes = [ep("soon", "9_0", "ABCD", goals="DF", extra={"bboxes": {"D": soon_box(1.0)}})]
    h, e = normalised(1.0, 0.0)["pred_obj_direction"]
    duet = {"instr_id": "9_0", "trajectory": {"path": [["A"], ["B", "C"], ["D"]], "obj_heading": [h],
                                              "obj_elevation": [e]}}  # fmt: skip
    assert evaluate("soon", episodes, [duet], graphs)["det_sr"] == 100.0


# --- CVDN ------------------------------------------------------------------------------------------------------


def test_cvdn_success_is_arrival_and_gp_is_progress_in_metres(graphs):
    # end panos D and E: d(A, nearest end) = 10
    episodes = [ep("cvdn", str(k), "ABCD", goals="DE") for k in range(3)]
    preds = [pred("0", "ABCD"), pred("1", "ABC"), pred("2", "ABF")]
    # 0: arrives: SR, SPL 10/10, GP 10.  1: 3 m from D but not at an end pano: no success, GP 10 - 3.
    # 2: walks away: GP 10 - 11 = -1.  NE (SAME's CVDN evaluation) is the distance to the reference path's end D:
    # 0, 3, d(F, D) 11
    assert evaluate("cvdn", episodes, preds, graphs) == approx({
        "tl": (10 + 7 + 7) / 3, "ne": (0 + 3 + 11) / 3, "sr": 100 / 3, "osr": 100 / 3, "spl": 100 / 3,
        "gp": (10 + 7 - 1) / 3, "num_episodes": 3, "missing": 0,
    })  # fmt: skip


def test_cvdn_ne_is_to_the_reference_end_not_the_nearest_end_pano(graphs):
    # the trusted path ends at E; stopping at D (also an end pano) succeeds, yet NE is d(D, E) = 4, as SAME scores it
    scores = evaluate("cvdn", [ep("cvdn", "0", "ABCDE", goals="DE")], [pred("0", "ABCD")], graphs)
    assert scores["sr"] == 100.0 and scores["ne"] == pytest.approx(4.0) and scores["gp"] == pytest.approx(10.0)


# --- ObjectNav -------------------------------------------------------------------------------------------------


def test_objnav_nearest_goal_and_demo_path(graphs):
    # goals E and F (instances visible from there), demonstration A B C D E (PL 14)
    episodes = [ep("objnav", "house_1", "ABCDE", goals="EF"), ep("objnav", "house_2", "ABCDE", goals="EF")]
    preds = [pred("house_1", "ABF"), pred("house_2", "ABCD")]
    # house_1 reaches F: NE 0, SPL 14 / max(7, 14) = 1; DTW(A B F, A B C D E) = 26, coverage over R of
    #   min distances 0 0 4 7 11; house_2 stops 4 m from E: failure
    cov = (2 + E(-4 / 3) + E(-7 / 3) + E(-11 / 3)) / 5
    cls_1 = cov * 14 * cov / (14 * cov + abs(14 * cov - 7))
    cov_2 = (4 + E(-4 / 3)) / 5  # house_2: only E is missed, 4 m from D
    cls_2 = cov_2 * 14 * cov_2 / (14 * cov_2 + abs(14 * cov_2 - 10))
    dtw_2 = 4.0  # A B C D against A B C D E: the last reference node costs d(D, E)
    assert evaluate("objnav", episodes, preds, graphs) == approx({
        "tl": (7 + 10) / 2, "ne": (0 + 4) / 2, "sr": 50.0, "osr": 50.0, "spl": 50.0,
        "ndtw": 100 * (E(-26 / 15) + E(-dtw_2 / 15)) / 2, "sdtw": 100 * E(-26 / 15) / 2,
        "cls": 100 * (cls_1 + cls_2) / 2, "num_episodes": 2, "missing": 0,
    })  # fmt: skip


def test_every_task_reports_its_keys(graphs):
    for task, keys in METRIC_KEYS.items():
        goals = "CD" if task in ("reverie", "soon", "cvdn", "objnav") else ""
        extra = {"bboxes": {"C": soon_box(0.0), "D": soon_box(0.0)}} if task == "soon" else {}
        scores = evaluate(task, [ep(task, "1_0", "ABCD", goals=goals, extra=extra)], [], graphs)
        assert list(scores) == [*keys, "num_episodes", "missing"] and scores["missing"] == 1


# --- bad submissions -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("preds", "message"),
    [
        ([pred("1_0", "AB"), pred("1_0", "ABC")], r"prediction 1: duplicated instr_id '1_0' \(also prediction 0\)"),
        ([pred("9_9", "AB")], r"prediction 0: unknown instr_id '9_9'"),
        ([pred("1_0", "ABQ")], r"prediction 1_0: field 'trajectory': step 2: viewpoint 'Q' is not in scan house"),
        ([pred("1_0", "ABD")], r"prediction 1_0: field 'trajectory': step 2: 'B' -> 'D' is not an edge"),
        (
            [pred("1_0", "BC")],
            r"prediction 1_0: field 'trajectory': trajectory starts at 'B', not at the episode start",
        ),
        ([{"instr_id": "1_0"}], r"prediction 0: missing field 'trajectory'"),
        ([{"trajectory": []}], r"prediction 0: missing field 'instr_id'"),
        ([{"instr_id": "1_0", "trajectory": "ABC"}], r"prediction 0 \(1_0\): field 'trajectory' must be a list"),
    ],
)
def test_bad_predictions_name_the_entry_and_field(graphs, preds, message):
    with pytest.raises(SubmissionError, match=message):
        evaluate("r2r", [ep("r2r", "1_0", "ABCD")], preds, graphs)


def test_episodes_that_cannot_be_scored(graphs):
    with pytest.raises(ValueError, match="duplicated episode instr_id '1_0'"):
        evaluate("r2r", [ep("r2r", "1_0", "ABCD"), ep("r2r", "1_0", "ABCD")], [], graphs)
    no_ref = Episode(task="r2r", instr_id="t_0", scan="house", start_vp="A", heading=0.0, instruction="go",
                     instr_encoding=(101, 102))  # fmt: skip
    with pytest.raises(ValueError, match="episode t_0: no reference path"):
        evaluate("r2r", [no_ref], [pred("t_0", "AB")], graphs)
    with pytest.raises(ValueError, match="no metrics for task 'r2r_ce'"):
        evaluate("r2r_ce", [], [], graphs)
