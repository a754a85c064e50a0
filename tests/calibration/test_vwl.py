"""VWL calibration (one vanishing point, known width and length): exactness and edge cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from centerloc3d.calibration import calibrate_vwl
from centerloc3d.geometry import CameraModel

LANE_WIDTH = 3.5
LENGTH = 6.0


def synthesize(cam, x0=1.0, ys=(20.0, 80.0), length_y=(25.0, 31.0), length_x=2.5):
    """VWL inputs seen by ``cam``: two road-parallel lines LANE_WIDTH apart and a LENGTH-long segment along the road."""
    def px(x, y):
        return cam.project(np.array([[x, y, 0.0]]))[0]

    lanes = np.array([[px(x0, ys[0]), px(x0, ys[1])], [px(x0 + LANE_WIDTH, ys[0]), px(x0 + LANE_WIDTH, ys[1])]])
    ends = np.array([px(length_x, length_y[0]), px(length_x, length_y[1])])
    assert length_y[1] - length_y[0] == LENGTH
    return lanes, ends


def assert_same_camera(got, f, tilt, pan, h):
    assert got.focal == pytest.approx(f, rel=1e-6)
    assert got.tilt == pytest.approx(tilt, abs=1e-9)
    assert got.pan == pytest.approx(pan, abs=1e-9)
    assert got.height == pytest.approx(h, abs=1e-6)
    assert got.roll == 0.0


def calibrate(f, tilt, pan, h, size, **kwargs):
    cam = CameraModel(f, tilt, pan, h, size)
    lanes, ends = synthesize(cam, **kwargs)
    return calibrate_vwl(lanes, LANE_WIDTH, ends, LENGTH, size)


@pytest.mark.parametrize("name", ["A", "B", "C", "D", "E"])
def test_vwl_exact_on_paper_scenes(name, paper_scenes):
    f, tilt, pan, h, size = paper_scenes[name]
    cams = calibrate(f, tilt, pan, h, size)
    assert_same_camera(cams[0], f, tilt, pan, h)


@pytest.mark.parametrize("pan", [0.0, 1e-4, -0.3])
def test_vwl_exact_for_pans(pan, paper_scenes):
    f, tilt, _, h, size = paper_scenes["A"]
    assert_same_camera(calibrate(f, tilt, pan, h, size)[0], f, tilt, pan, h)


def test_vwl_pan_exactly_zero():
    cams = calibrate(2500.0, 0.2, 0.0, 9.0, (1920, 1080))
    assert_same_camera(cams[0], 2500.0, 0.2, 0.0, 9.0)
    assert cams[0].pan == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("pan", [5e-4, -5e-4, 1e-6])
def test_vwl_pan_below_one_milliradian(pan):
    assert_same_camera(calibrate(2500.0, 0.2, pan, 9.0, (1920, 1080))[0], 2500.0, 0.2, pan, 9.0)


def test_vwl_tilt_near_zero_works_or_raises_clearly():
    # tilt 0.02 rad: the road vanishes 40 px above the centre; far road points are needed
    f, tilt, pan, h = 2000.0, 0.02, 0.1, 10.0
    cam = CameraModel(f, tilt, pan, h, (1920, 1080))
    lanes, ends = synthesize(cam, ys=(100.0, 400.0), length_y=(150.0, 156.0))
    try:
        cams = calibrate_vwl(lanes, LANE_WIDTH, ends, LENGTH, (1920, 1080))
    except ValueError as exc:
        assert "VWL" in str(exc)
        return
    assert cams[0].focal == pytest.approx(f, rel=1e-6)
    assert cams[0].tilt == pytest.approx(tilt, abs=1e-9)
    assert cams[0].pan == pytest.approx(pan, abs=1e-9)
    assert cams[0].height == pytest.approx(h, abs=1e-5)


def test_vwl_reprojects_its_inputs(paper_scenes):
    f, tilt, pan, h, size = paper_scenes["C"]
    true = CameraModel(f, tilt, pan, h, size)
    lanes, ends = synthesize(true)
    for cam in calibrate_vwl(lanes, LANE_WIDTH, ends, LENGTH, size):  # every returned root is consistent
        g = cam.backproject(ends, 0.0)
        assert np.linalg.norm(g[0] - g[1]) == pytest.approx(LENGTH, rel=1e-6)
        np.testing.assert_allclose(cam.vanishing_point(), true.vanishing_point(), atol=1e-6)


def test_vwl_explicit_vanishing_point():
    true = CameraModel(2500.0, 0.2, 0.1, 9.0, (1920, 1080))
    lanes, ends = synthesize(true)
    cams = calibrate_vwl(lanes, LANE_WIDTH, ends, LENGTH, (1920, 1080), vanishing_point=true.vanishing_point())
    assert_same_camera(cams[0], 2500.0, 0.2, 0.1, 9.0)


# --------------------------------------------------------------------------- invalid inputs
GOOD_CAM = CameraModel(2500.0, 0.2, 0.1, 9.0, (1920, 1080))
GOOD_LANES, GOOD_ENDS = synthesize(GOOD_CAM)


def test_vwl_vanishing_point_below_principal_point_raises():
    lanes = np.array([[[0.0, 1080.0], [900.0, 820.0]], [[1920.0, 1080.0], [1020.0, 820.0]]])  # meet at v ~ 797 > 540
    with pytest.raises(ValueError, match="vanishing_point"):
        calibrate_vwl(lanes, LANE_WIDTH, [[960.0, 1000.0], [960.0, 900.0]], LENGTH, (1920, 1080))


def test_vwl_explicit_vanishing_point_below_principal_point_raises():
    with pytest.raises(ValueError, match="vanishing_point"):
        calibrate_vwl(GOOD_LANES, LANE_WIDTH, GOOD_ENDS, LENGTH, (1920, 1080), vanishing_point=(960.0, 700.0))


def test_vwl_parallel_lane_lines_raise():
    lanes = np.array([[[100.0, 1000.0], [500.0, 200.0]], [[300.0, 1000.0], [700.0, 200.0]]])
    with pytest.raises(ValueError, match="parallel"):
        calibrate_vwl(lanes, LANE_WIDTH, GOOD_ENDS, LENGTH, (1920, 1080))


def test_vwl_zero_length_lane_segment_raises():
    lanes = GOOD_LANES.copy()
    lanes[1, 1] = lanes[1, 0]
    with pytest.raises(ValueError, match=r"lane_lines\[1\]"):
        calibrate_vwl(lanes, LANE_WIDTH, GOOD_ENDS, LENGTH, (1920, 1080))


def test_vwl_zero_length_length_points_raise():
    ends = np.array([GOOD_ENDS[0], GOOD_ENDS[0]])
    with pytest.raises(ValueError, match="length_points"):
        calibrate_vwl(GOOD_LANES, LANE_WIDTH, ends, LENGTH, (1920, 1080))


def _with_nan(field):
    args = dict(lane_lines=GOOD_LANES.copy(), lane_width=LANE_WIDTH, length_points=GOOD_ENDS.copy(), length=LENGTH)
    if field == "lane_lines":
        args[field][0, 1, 0] = math.nan
    elif field == "length_points":
        args[field][1, 1] = math.nan
    else:
        args[field] = math.nan
    return args


@pytest.mark.parametrize("field", ["lane_lines", "length_points", "lane_width", "length"])
def test_vwl_nan_raises_naming_the_field(field):
    with pytest.raises(ValueError, match=field):
        calibrate_vwl(image_size=(1920, 1080), **_with_nan(field))


@pytest.mark.parametrize("field, value", [("lane_width", 0.0), ("lane_width", -3.5), ("length", 0.0), ("length", -6.0)])
def test_vwl_non_positive_lengths_raise(field, value):
    args = dict(lane_lines=GOOD_LANES, lane_width=LANE_WIDTH, length_points=GOOD_ENDS, length=LENGTH)
    args[field] = value
    with pytest.raises(ValueError, match=field):
        calibrate_vwl(image_size=(1920, 1080), **args)


def test_vwl_length_points_on_one_row_raise():
    ends = np.array([GOOD_ENDS[0], GOOD_ENDS[0] + (50.0, 0.0)])
    with pytest.raises(ValueError, match="length_points"):
        calibrate_vwl(GOOD_LANES, LANE_WIDTH, ends, LENGTH, (1920, 1080))


def test_vwl_wrong_shape_raises():
    with pytest.raises(ValueError, match="lane_lines"):
        calibrate_vwl(GOOD_LANES[0], LANE_WIDTH, GOOD_ENDS, LENGTH, (1920, 1080))
