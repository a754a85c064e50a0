"""Calibration from one image: synthetic road of a known camera (detection, vanishing point, dashes, VWL)."""
from __future__ import annotations

import numpy as np
import pytest

from centerloc3d.calibration.auto import calibrate_from_lane_lines
from centerloc3d.calibration.from_image import calibrate_image
from centerloc3d.calibration.lane_markings import LaneLine, Segments, dash_comb, road_vanishing_point


def test_image_calibration_recovers_the_camera(road_image):
    image, mask, true = road_image
    found = calibrate_image(image, mask)
    np.testing.assert_allclose(found.vanishing_point, true.vanishing_point(), atol=3.0)
    cam = found.result.camera
    assert cam.focal == pytest.approx(true.focal, rel=0.03)
    assert cam.height == pytest.approx(true.height, rel=0.03)
    assert sum(found.dashed) == 2 and len(found.dashed) == 4  # two dashed dividers, two solid edges
    # a 9 m period and a 3.5 m width anywhere on the road measure within 2 %
    a, b = cam.backproject(true.project([[1.75, 20.0, 0.0], [1.75, 29.0, 0.0]]), 0.0)
    assert np.linalg.norm(a - b) == pytest.approx(9.0, rel=0.02)
    a, b = cam.backproject(true.project([[-1.75, 40.0, 0.0], [1.75, 40.0, 0.0]]), 0.0)
    assert np.linalg.norm(a - b) == pytest.approx(3.5, rel=0.02)
    assert 0.0 < found.result.confidence <= 1.0


def test_image_calibration_is_deterministic_and_the_mask_matters(road_image):
    image, mask, _ = road_image
    a, b = calibrate_image(image, mask, seed=3), calibrate_image(image, mask, seed=3)
    np.testing.assert_array_equal(a.vanishing_point, b.vanishing_point)
    with pytest.raises(ValueError, match="marking segment"):
        calibrate_image(image, np.zeros_like(mask))


def test_wrong_priors_scale_the_camera(road_image):
    # everything measured is in units of the priors: a 10 % wider lane prior gives a 10 % higher camera
    image, mask, true = road_image
    base = calibrate_image(image, mask).result.camera
    wide = calibrate_image(image, mask, lane_width=3.85, dash=(3.3, 6.6)).result.camera
    assert wide.height / base.height == pytest.approx(1.1, rel=1e-3)
    assert wide.focal == pytest.approx(base.focal, rel=1e-3)


def pieces(vp, ts):
    """Segments on the ray from ``vp`` straight down, with inverse distances ``t`` spans ``ts`` [(t_near, t_far)]."""
    ends = np.array([[[vp[0], vp[1] + 1.0 / t0], [vp[0], vp[1] + 1.0 / t1]] for t0, t1 in ts])
    n = len(ts)
    return Segments(ends, np.full(n, 3.0), np.full(n, 100.0))


def test_dash_comb_keeps_the_regular_dashes_only():
    vp = np.array([500.0, -100.0])
    # dashes: span 0.0005, step 0.0015 (ratio 3), one missing step; plus a short blob and a long piece
    starts = [0.002, 0.0035, 0.0065, 0.008]
    ts = [(s, s + 0.0005) for s in starts] + [(0.0044, 0.00445), (0.0090, 0.0150)]
    seg = pieces(vp, [(b, a) for a, b in ts])
    line = LaneLine(0.0, np.array([1.0, 0.0, -vp[0]]), seg)
    np.testing.assert_array_equal(np.sort(dash_comb(line, vp)), [0, 1, 2, 3])
    # pieces of unequal spans (posts, reflectors, clutter) form no comb
    clutter = pieces(vp, [(0.0025, 0.0020), (0.0052, 0.0040), (0.0110, 0.0080)])  # spans 0.5, 1.2, 3 (x 1e-3)
    assert len(dash_comb(LaneLine(0.0, line.line, clutter), vp)) == 0


def test_road_vanishing_point_ransac_ignores_outliers():
    vp = np.array([800.0, -50.0])
    rng = np.random.default_rng(0)
    ends = []
    for angle in np.radians([-40, -20, 0, 25, 45]):
        d = np.array([np.sin(angle), np.cos(angle)])
        for r in (600.0, 800.0, 1000.0):
            ends.append([vp + d * r, vp + d * (r + 60.0)])
    for _ in range(4):  # clutter
        p = rng.uniform([0, 300], [1900, 1000])
        ends.append([p, p + rng.normal(0, 40, 2)])
    seg = Segments(np.array(ends), np.ones(len(ends)), np.ones(len(ends)))
    est, inl = road_vanishing_point(seg, seed=1, above_row=540.0)
    np.testing.assert_allclose(est, vp, atol=1e-6)
    assert inl[:15].all() and inl.sum() <= 16


def test_calibrate_from_lane_lines_rejects_bad_priors():
    with pytest.raises(ValueError, match="lane width"):
        calibrate_from_lane_lines((900.0, -50.0), [], [], (1920, 1080), lane_width=0.0)
    with pytest.raises(ValueError, match="dash"):
        calibrate_from_lane_lines((900.0, -50.0), [], [], (1920, 1080), dash=(3.0, -6.0))
    with pytest.raises(ValueError, match="not above the principal point"):
        calibrate_from_lane_lines((900.0, 700.0), [], [], (1920, 1080))
