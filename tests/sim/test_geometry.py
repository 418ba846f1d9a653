"""MatterSim view geometry, hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from samenav.sim import geometry as geo


def test_view_index_convention():
    assert geo.NUM_VIEWS == 36
    assert geo.view_heading(0) == 0 and geo.view_elevation(0) == -math.radians(30)  # row 0 looks down
    assert geo.view_heading(15) == pytest.approx(math.pi / 2) and geo.view_elevation(15) == 0
    assert geo.view_heading(35) == pytest.approx(math.radians(330)) and geo.view_elevation(35) == pytest.approx(
        math.radians(30)
    )


@pytest.mark.parametrize(
    ("offset", "heading", "elevation", "pid"),
    [
        ((0, 2, 0), 0.0, 0.0, 12),  # due north (+y), level: heading 0, horizon row
        ((2, 0, 0), math.pi / 2, 0.0, 15),  # due east: heading grows turning right
        ((0, -2, 0), math.pi, 0.0, 18),  # due south
        ((-2, 0, 0), 3 * math.pi / 2, 0.0, 21),  # due west
        ((0, 1, -1), 0.0, -math.pi / 4, 0),  # north, 45 deg down -> row 0 (-30 deg)
        ((0, 0.5, -2), 0.0, math.atan2(-2, 0.5), 0),  # straight down-ish: still the lower row
        ((0, -2, 1.2), math.pi, math.atan2(1.2, 2), 30),  # south, 31 deg up -> row 2, heading step 6
        ((-1, -(3**0.5), 0), math.radians(210), 0.0, 19),  # heading 210 deg -> step 7
    ],
)
def test_neighbour_direction_and_point_id(offset, heading, elevation, pid):
    h, e = geo.heading_elevation(np.array(offset, float))
    assert h == pytest.approx(heading) and e == pytest.approx(elevation)
    assert geo.point_id(h, e) == pid


def test_point_id_ties_go_to_the_lower_index():
    # 15 deg up, heading 0: exactly between view 12 (level) and view 24 (+30 deg)
    assert geo.point_id(0.0, math.radians(15)) == 12
    assert geo.point_id(math.radians(350), 0.0) == 12  # wraps around: 350 deg is nearest to 0 deg
    np.testing.assert_array_equal(geo.point_id(np.array([0.0, math.pi]), np.array([0.0, -1.0])), [12, 6])


def test_snap_heading_is_mattersims_discretisation():
    np.testing.assert_allclose(
        geo.snap_heading(np.array([0.26, 0.27, 6.2, -0.1, math.radians(45)])),
        [0, math.radians(30), 0, 0, math.radians(60)],  # 45 deg is a half: rounds up
    )


def test_relative_angles_wrap():
    h, e = geo.relative_angles(math.radians(10), 0.2, math.radians(350), 0.1)
    assert h == pytest.approx(math.radians(20)) and e == pytest.approx(0.1)
    assert geo.relative_angles(0.0, 0.0, math.pi)[0] == pytest.approx(-math.pi)  # [-pi, pi)


def test_angle_feature():
    f = geo.angle_feature(math.pi / 2, -math.pi / 6, 8)
    np.testing.assert_allclose(f, [1, 0, -0.5, math.sqrt(3) / 2] * 2, atol=1e-7)
    assert f.dtype == np.float32
    assert geo.angle_feature(np.zeros((2, 3)), 0.0).shape == (2, 3, 4)
    with pytest.raises(ValueError, match="multiple of 4"):
        geo.angle_feature(0.0, 0.0, 6)


def test_view_angle_features_are_relative_to_the_agent():
    f = geo.view_angle_features(math.pi / 2)  # facing east
    np.testing.assert_allclose(f[15], [0, 1, 0, 1], atol=1e-7)  # the view straight ahead
    np.testing.assert_allclose(f[12], [-1, 0, 0, 1], atol=1e-7)  # north is 90 deg to the left
    np.testing.assert_allclose(f[3], [0, 1, -0.5, math.sqrt(3) / 2], atol=1e-7)  # ahead, looking down
