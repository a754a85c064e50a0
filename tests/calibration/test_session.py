"""Session calibration from measured distances: the vp1-only start, lane-line vanishing point, held-out guarantee."""
from __future__ import annotations

import numpy as np
import pytest

from centerloc3d.calibration.session import (
    calibrate_from_marks,
    lines_intersection,
    start_from_vp1,
    with_vanishing_point,
)
from centerloc3d.calibration.vwl import line_through
from centerloc3d.geometry import CameraModel

SIZE = (1920, 1080)
TRUE = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, SIZE)  # scene A


def session_marks(camera, noise_px=0.0, seed=0):
    """Lane dashes (6 m, along) and lane widths (3.5 m, across) as a BrnoCompSpeed session has them."""
    rng = np.random.default_rng(seed)
    marks, flags = [], []
    for x in (-1.75, 1.75, 5.25):
        for y in (25.0, 40.0, 60.0):
            a, b = camera.project([[x, y, 0.0], [x, y + 6.0, 0.0]]) + rng.normal(0, noise_px, (2, 2))
            marks.append((tuple(a), tuple(b), 6.0))
            flags.append(True)
    for y in (30.0, 50.0, 70.0):
        a, b = camera.project([[-1.75, y, 0.0], [1.75, y, 0.0]]) + rng.normal(0, noise_px, (2, 2))
        marks.append((tuple(a), tuple(b), 3.5))
        flags.append(False)
    return marks, flags


def test_start_from_vp1_recovers_an_exact_camera():
    marks, flags = session_marks(TRUE)
    cam, how = start_from_vp1(TRUE.vanishing_point(), marks, flags, SIZE)
    assert "VWL" in how
    assert cam.focal == pytest.approx(TRUE.focal, rel=1e-6) and cam.height == pytest.approx(TRUE.height, rel=1e-6)


def test_start_from_vp1_with_along_marks_only_uses_the_focal_scan():
    marks, flags = session_marks(TRUE)
    along = [m for m, f in zip(marks, flags) if f]
    cam, how = start_from_vp1(TRUE.vanishing_point(), along, [True] * len(along), SIZE)
    assert "scan" in how
    np.testing.assert_allclose(cam.vanishing_point(), TRUE.vanishing_point(), atol=1e-6)
    with pytest.raises(ValueError, match="above the principal point"):
        start_from_vp1((900.0, 800.0), marks, flags, SIZE)


def test_lines_intersection_and_with_vanishing_point():
    vp = TRUE.vanishing_point()
    lines = [line_through(vp, TRUE.project([[x, 30.0, 0.0]])[0]) for x in (-3.5, 0.0, 3.5, 7.0)]
    np.testing.assert_allclose(lines_intersection(lines), vp, atol=1e-6)
    with pytest.raises(ValueError, match="parallel"):
        lines_intersection([[1.0, 0.0, -5.0], [2.0, 0.0, -20.0]])
    rolled = CameraModel(2500.0, 0.2, 0.3, 9.0, SIZE, (960.5, 540.5), roll=0.03)
    turned = with_vanishing_point(rolled, vp)
    np.testing.assert_allclose(turned.vanishing_point(), vp, atol=1e-6)
    assert turned.roll == pytest.approx(0.03) and turned.focal == 2500.0 and turned.height == 9.0


def test_calibrate_from_marks_fixes_a_bad_start_and_never_ends_worse():
    marks, flags = session_marks(TRUE, noise_px=0.3)
    bad = CameraModel(TRUE.focal * 1.1, TRUE.tilt * 1.05, TRUE.pan, TRUE.height * 1.12, SIZE)
    res = calibrate_from_marks(bad, marks, flags, seed=0, road_vp=TRUE.vanishing_point())
    held = [marks[i] for i in res.held_out]
    from centerloc3d.calibration import mark_errors

    e = lambda cam: float(np.mean(np.abs(mark_errors(cam, held))))  # noqa: E731
    assert not res.kept_start and e(res.chosen) < 0.01 < e(bad)
    # from the truth itself, a refinement on noisy marks may lose on the held-out ones: then the start is kept
    res = calibrate_from_marks(TRUE, marks, flags, seed=0)
    assert e(res.chosen) <= e(TRUE)
    assert res.chosen is (TRUE if res.kept_start else res.refined)
