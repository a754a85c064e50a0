"""CameraModel.replace and CameraModel.from_road_vanishing_point."""
import math

import numpy as np
import pytest

from centerloc3d.geometry import CameraModel, road_vanishing_point_angles


def test_replace_changes_only_the_given_fields():
    cam = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080), (955.0, 541.0), 0.01)
    taller = cam.replace(height=12.0)
    assert taller.height == 12.0
    assert (taller.focal, taller.tilt, taller.pan, taller.roll) == (cam.focal, cam.tilt, cam.pan, cam.roll)
    assert taller.principal_point == cam.principal_point and taller.image_size == cam.image_size
    np.testing.assert_array_equal(cam.replace().P, cam.P)


def test_replace_refuses_unknown_fields_and_matrix_cameras():
    cam = CameraModel(1000.0, 0.2, 0.1, 8.0, (640, 480))
    with pytest.raises(ValueError, match="unknown field"):
        cam.replace(hieght=3.0)
    with pytest.raises(ValueError, match="focal"):
        cam.replace(focal=-1.0)
    with pytest.raises(ValueError, match="paper-form"):
        CameraModel.from_matrix(np.diag([1.0, 2.0, 3.0, 0.0])[:3] + [[0, 0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 1]],
                                (640, 480)).replace(height=1.0)


@pytest.mark.parametrize("roll", [0.0, 0.03, -0.05])
def test_from_road_vanishing_point_round_trip(roll):
    cam = CameraModel(3384.25, 0.26295, -0.24869, 8.12649, (1920, 1080), (950.0, 545.0), roll)
    back = CameraModel.from_road_vanishing_point(cam.vanishing_point(), cam.focal, cam.height, cam.image_size,
                                                 cam.principal_point, roll)
    assert back.tilt == pytest.approx(cam.tilt, abs=1e-12) and back.pan == pytest.approx(cam.pan, abs=1e-12)
    np.testing.assert_allclose(back.P, cam.P, rtol=1e-9)


def test_road_vanishing_point_angles_formula():
    f, u0, v0 = 1200.0, 150.0, -400.0
    tilt, pan = road_vanishing_point_angles((960.0 + u0, 540.0 + v0), f, (960.0, 540.0))
    assert tilt == math.atan(-v0 / f) and pan == math.atan(-u0 * math.cos(tilt) / f)
