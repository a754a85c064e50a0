"""Joint robust fit: line residuals by hand, recovery of a known camera, one bad mark cannot drag it, pp fixed."""
from __future__ import annotations

import math

import numpy as np
import pytest

from centerloc3d.calibration import mark_errors
from centerloc3d.calibration.robust import fit_camera, line_anchors, line_vp_sines, scale_to_marks
from centerloc3d.calibration.vwl import line_through
from centerloc3d.geometry import CameraModel

SIZE = (1920, 1080)
TRUE = CameraModel(2000.0, 0.25, 0.3, 9.0, SIZE, (960.5, 540.5), roll=0.03)
START = TRUE.replace(focal=2300.0, tilt=0.27, pan=0.33, height=7.8, roll=0.0)


def test_line_vp_sines_by_hand():
    vertical = [[1.0, 0.0, 0.0]]  # u = 0
    anchors = line_anchors(vertical, (5.0, 3.0))
    np.testing.assert_allclose(anchors, [[0.0, 3.0]])  # the foot of (5, 3) on u = 0
    # from (0, 3) to (10, 13): 45 degrees off the line
    np.testing.assert_allclose(np.abs(line_vp_sines(vertical, anchors, [10.0, 13.0, 1.0])), [math.sqrt(0.5)])
    # a point at infinity straight down the line: aligned; across it: perpendicular
    np.testing.assert_allclose(line_vp_sines(vertical, anchors, [0.0, 1.0, 0.0]), [0.0])
    np.testing.assert_allclose(np.abs(line_vp_sines(vertical, anchors, [1.0, 0.0, 0.0])), [1.0])


def session(camera):
    """Marks (dashes along, widths across), lane lines (through vp1), measurement lines (through vp2) of ``camera``."""
    marks = []
    for x in (-1.75, 1.75, 5.25):
        for y in (25.0, 45.0, 70.0):
            a, b = camera.project([[x, y, 0.0], [x, y + 6.0, 0.0]])
            marks.append((a, b, 6.0))
    for y in (30.0, 60.0):
        a, b = camera.project([[-1.75, y, 0.0], [5.25, y, 0.0]])
        marks.append((a, b, 7.0))
    lanes = [line_through(*camera.project([[x, 20.0, 0.0], [x, 90.0, 0.0]])) for x in (-1.75, 1.75, 5.25)]
    across = [line_through(*camera.project([[-3.0, y, 0.0], [7.0, y, 0.0]])) for y in (28.0, 65.0)]
    return marks, np.array(lanes), np.array(across)


def test_fit_recovers_the_true_camera_with_lines_and_marks():
    marks, lanes, across = session(TRUE)
    assert np.mean(np.abs(mark_errors(START, marks))) > 0.05
    cam = fit_camera(START, marks, parallel_lines=lanes, perpendicular_lines=across,
                     free=("focal", "tilt", "pan", "height", "roll"))
    assert cam.focal == pytest.approx(TRUE.focal, rel=2e-3)
    assert cam.height == pytest.approx(TRUE.height, rel=2e-3)
    assert cam.roll == pytest.approx(TRUE.roll, abs=2e-4)
    np.testing.assert_allclose(cam.vanishing_point(), TRUE.vanishing_point(), atol=0.5)
    assert cam.principal_point == START.principal_point  # fixed
    assert np.max(np.abs(mark_errors(cam, marks))) < 2e-3


def test_one_bad_mark_does_not_drag_the_robust_fit():
    marks, lanes, across = session(TRUE)
    bad = list(marks)
    a, b, _ = bad[4]
    bad[4] = (a, b, 9.0)  # a 6 m dash recorded as 9 m
    kw = dict(parallel_lines=lanes, perpendicular_lines=across, free=("focal", "tilt", "pan", "height", "roll"))
    robust = fit_camera(START, bad, loss="soft_l1", **kw)
    linear = fit_camera(START, bad, loss="linear", **kw)
    good = [m for i, m in enumerate(marks) if i != 4]
    e_robust, e_linear = (float(np.mean(np.abs(mark_errors(c, good)))) for c in (robust, linear))
    assert e_robust < 0.01 < e_linear


def test_scale_to_marks_is_the_least_squares_height():
    marks, _, _ = session(TRUE)
    cam = scale_to_marks(TRUE.replace(height=4.5), marks)
    assert cam.height == pytest.approx(TRUE.height, rel=1e-9)


def test_fit_camera_errors():
    with pytest.raises(ValueError, match="unknown free parameter"):
        fit_camera(START, [], parallel_lines=[[1.0, 0.0, 0.0]], free=("skew",))
    with pytest.raises(ValueError, match="marks or lines"):
        fit_camera(START, [])
    assert fit_camera(START, [], parallel_lines=[[1.0, 0.0, 0.0]], free=()) is START


# --------------------------------------------------------------------------- lane width as a scale; free principal point
def test_lane_positions_and_mean_width_by_hand():
    lanes = [line_through(*TRUE.project([[x, 20.0, 0.0], [x, 90.0, 0.0]])) for x in (-1.75, 1.75, 5.25, 8.75)]
    row = float(TRUE.project([[3.0, 40.0, 0.0]])[0, 1])
    from centerloc3d.calibration.robust import lane_positions, mean_lane_width

    np.testing.assert_allclose(lane_positions(TRUE, lanes, row), [-1.75, 1.75, 5.25, 8.75], atol=1e-9)
    assert mean_lane_width(TRUE, lanes, row) == pytest.approx(3.5, abs=1e-9)
    # widths on the road scale with the camera height: a camera 20 % higher sees the lanes 20 % wider
    assert mean_lane_width(TRUE.replace(height=1.2 * TRUE.height), lanes, row) == pytest.approx(4.2, abs=1e-9)
    # a row above the horizon has no road under it
    assert math.isnan(mean_lane_width(TRUE, lanes, float(TRUE.vanishing_point()[1]) - 50.0))


def test_a_known_lane_width_alone_gives_the_scale():
    _, lanes, across = session(TRUE)
    start = TRUE.replace(height=1.25 * TRUE.height)  # right angles, 25 % too high: every length 25 % too long
    cam = fit_camera(start, [], parallel_lines=lanes, perpendicular_lines=across, free=("height",), lane_width=3.5)
    assert cam.height == pytest.approx(TRUE.height, rel=1e-6)
    # without the width the lines say nothing about the scale: the weak prior keeps the start's height
    same = fit_camera(start, [], parallel_lines=lanes, perpendicular_lines=across, free=("height",))
    assert same.height == pytest.approx(start.height, rel=1e-6)
    # a wrong standard scales the camera by its ratio
    wide = fit_camera(start, [], parallel_lines=lanes, perpendicular_lines=across, free=("height",), lane_width=3.75)
    assert wide.height == pytest.approx(TRUE.height * 3.75 / 3.5, rel=1e-6)


def test_lane_width_errors_are_clear():
    marks, lanes, _ = session(TRUE)
    with pytest.raises(ValueError, match="two or more road-parallel lines"):
        fit_camera(START, marks, parallel_lines=lanes[:1], lane_width=3.5)
    with pytest.raises(ValueError, match="lane_width"):
        fit_camera(START, marks, parallel_lines=lanes, lane_width=-3.5)


def test_free_principal_point_fits_the_road_plane_exactly():
    """One plane fixes only two of focal, pp_u, pp_v (Zhang's two constraints per plane): the freed fit is not unique,
    but every camera it may pick maps the road exactly as the true one does, which a fixed, wrong pp cannot."""
    true = TRUE.replace(principal_point=(1010.0, 510.0))
    marks, lanes, across = session(true)
    free = ("focal", "tilt", "pan", "height", "roll")
    fixed = fit_camera(START, marks, parallel_lines=lanes, perpendicular_lines=across, free=free)
    freed = fit_camera(START, marks, parallel_lines=lanes, perpendicular_lines=across, free=free + ("pp_u", "pp_v"))
    assert fixed.principal_point == START.principal_point and freed.principal_point != START.principal_point
    assert np.max(np.abs(mark_errors(freed, marks))) < 1e-4 < 1e-3 < np.max(np.abs(mark_errors(fixed, marks)))
    # distances elsewhere on the road (not fitted) come out as the true camera measures them
    road = [(*true.project([[x, y, 0.0], [x + dx, y + dy, 0.0]]), math.hypot(dx, dy))
            for x, y, dx, dy in ((-6.0, 15.0, 10.0, 0.0), (0.0, 100.0, 0.0, 30.0), (4.0, 20.0, 6.0, 50.0), (8.0, 140.0, -12.0, 5.0))]
    assert np.max(np.abs(mark_errors(freed, road))) < 1e-3 < np.max(np.abs(mark_errors(fixed, road)))
