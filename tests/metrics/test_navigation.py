"""Every metric of docs/data.md (Metric conventions) on hand-worked paths of the house (tests/metrics/conftest.py)."""

from __future__ import annotations

import math

import pytest

from samenav.metrics import navigation as nav

BACKTRACK = ["A", "B", "F", "B", "C", "D"]  # detour to F and back: 3 + 4 + 4 + 4 + 3
SHORTEST = ["A", "B", "C", "D"]


def test_trajectory_length_counts_backtracking(house):
    assert nav.trajectory_length(house, BACKTRACK) == 18.0
    assert nav.trajectory_length(house, ["A"]) == 0.0
    assert nav.trajectory_length(house, ["A", "A", "B"]) == 3.0  # turning in place costs nothing


def test_ne_sr_osr(house):
    assert nav.navigation_error(house, BACKTRACK, "D") == 0.0
    assert nav.navigation_error(house, ["A", "B", "F"], "D") == 11.0
    assert nav.navigation_error(house, ["A", "B", "F"], ["D", "F"]) == 0.0  # goal sets: the nearest
    assert not nav.success(house, ["A", "B", "C"], "D")  # NE = 3.0 exactly: strict < 3
    assert nav.success(house, ["A", "B", "C"], "D", threshold=3.01)
    overshoot = ["A", "B", "C", "D", "E"]  # passes the goal, stops 4 m past it
    assert not nav.success(house, overshoot, "D") and nav.oracle_success(house, overshoot, "D")
    assert nav.oracle_error(house, ["A", "B", "F"], "D") == 7.0  # B is the closest visited viewpoint
    assert nav.distance_to_goal(house, "A", ["E", "F"]) == 7.0


def test_spl(house):
    tl = nav.trajectory_length(house, BACKTRACK)
    assert nav.spl(True, tl, 10.0) == pytest.approx(10 / 18)
    assert nav.spl(True, 7.0, 10.0) == 1.0  # shorter than the reference: capped at 1
    assert nav.spl(False, tl, 10.0) == 0.0
    assert nav.spl(True, 0.0, 0.0) == 0.0  # max(TL, L, 0.01) never divides by zero


def test_dtw_and_ndtw_with_backtracking(house):
    # cost rows (P) x columns (R = A B C D):    DTW table:
    #   A [0, 3, 7, 10]                            [ 0,  3, 10, 20]
    #   B [3, 0, 4,  7]                            [ 3,  0,  4, 11]
    #   F [7, 4, 8, 11]                            [10,  4,  8, 15]
    #   B [3, 0, 4,  7]                            [13,  4,  8, 15]
    #   C [7, 4, 0,  3]                            [20,  8,  4,  7]
    #   D [10, 7, 3, 0]                            [30, 15,  7,  4]
    assert nav.dtw(house, BACKTRACK, SHORTEST) == 4.0
    assert nav.ndtw(house, BACKTRACK, SHORTEST) == pytest.approx(math.exp(-4 / (3 * 4)))
    assert nav.ndtw(house, SHORTEST, SHORTEST) == 1.0
    assert nav.sdtw(house, BACKTRACK, SHORTEST) == pytest.approx(math.exp(-1 / 3))
    assert nav.sdtw(house, ["A", "B", "C"], SHORTEST) == 0.0  # NE = 3: not a success


def test_ndtw_and_cls_with_a_non_shortest_reference(house):
    ref = ["A", "B", "F", "B", "C"]  # RxR-style detour, PL(R) = 15; |R| = 5 (revisits count)
    pred = ["A", "B", "C"]  # PL(P) = 7
    # DTW rows A [0 3 10 13 20], B [3 0 4 4 8], C [10 4 8 8 4]
    assert nav.dtw(house, pred, ref) == 4.0
    assert nav.ndtw(house, pred, ref) == pytest.approx(math.exp(-4 / 15))
    coverage = (4 + math.exp(-4 / 3)) / 5  # every r is visited except F, 4 m from B
    expected = coverage * 15
    assert nav.cls(house, pred, ref) == pytest.approx(coverage * expected / (expected + abs(expected - 7)))
    assert nav.cls(house, pred, ref) == pytest.approx(0.586977, abs=1e-6)


def test_cls_uses_metres_not_viewpoint_counts(house):
    # same viewpoints count, different lengths: B-F is 4 m, B-A 3 m
    expected = 1.0 * 7  # R = A B C fully covered
    assert nav.cls(house, ["A", "B", "C"], ["A", "B", "C"]) == 1.0
    assert nav.cls(house, ["A", "B", "C", "D"], ["A", "B", "C"]) == pytest.approx(expected / (expected + 3))
    assert nav.cls(house, ["A"], ["A"]) == 1.0  # 0/0 length term taken as 1


def test_goal_progress(house):
    assert nav.goal_progress(house, ["A", "B", "C"], ["D", "E"]) == 10.0 - 3.0
    assert nav.goal_progress(house, ["A", "B", "F"], ["D"]) == 10.0 - 11.0  # moving away is negative


def test_goal_sets_reverie_style():
    assert nav.goal_reached(["A", "B"], {"B", "E"}) and not nav.goal_reached(["B", "A"], {"B"})
    assert nav.goal_visited(["B", "A"], {"B"}) and not nav.goal_visited(["A"], {"B"})


def test_unknown_viewpoint(house):
    with pytest.raises(KeyError, match="'Q' is not in scan house"):
        nav.trajectory_length(house, ["A", "Q"])


# --- SOON detection -------------------------------------------------------------------------------------------


def box(centre: float, half_width: float, half_height: float = 0.1) -> dict:
    corner = {"left_top": (-1, 1), "right_top": (1, 1), "right_bottom": (1, -1), "left_bottom": (-1, -1)}
    target = {k: {"heading": (centre + sx * half_width) % (2 * math.pi), "elevation": sy * half_height}
              for k, (sx, sy) in corner.items()}  # fmt: skip
    target["center"] = {"heading": centre, "elevation": 0.0}
    return target


def test_soon_direction_normalisation():
    assert nav.soon_direction(math.pi, 0.0) == (0.5, 0.5)
    assert nav.soon_direction(-math.pi / 2, math.pi / 2) == (0.75, 0.75)


def test_detection_inside_the_polygon():
    target = box(math.pi / 2, 0.2)
    assert nav.detection_success(*nav.soon_direction(math.pi / 2, 0.0), target)
    assert nav.detection_success(*nav.soon_direction(math.pi / 2, 0.0), target, wrap_heading=False)
    assert not nav.detection_success(*nav.soon_direction(math.pi / 2 + 0.3, 0.0), target)
    assert not nav.detection_success(*nav.soon_direction(math.pi / 2, 0.15), target)  # above the box


def test_detection_box_straddling_heading_zero():
    target = box(0.0, 0.2)  # corners at 2pi - 0.2 and 0.2
    pred = nav.soon_direction(0.05, 0.0)
    assert nav.detection_success(*pred, target)
    assert not nav.detection_success(*pred, target, wrap_heading=False)  # the reference's bug, reproducible


def test_point_in_polygon_boundary_is_outside():
    square = [(0, 0), (1, 0), (1, 1), (0, 1)]
    assert nav.point_in_polygon(0.5, 0.5, square)
    assert not nav.point_in_polygon(1.0, 0.5, square) and not nav.point_in_polygon(0.0, 0.0, square)
    assert not nav.point_in_polygon(1.5, 0.5, square)
