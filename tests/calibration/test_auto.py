"""Calibration from one image: synthetic road of a known camera (detection, vanishing point, dashes, VWL)."""
from __future__ import annotations

import numpy as np
import pytest

from centerloc3d.calibration.auto import calibrate_from_lane_lines
from centerloc3d.calibration.from_image import calibrate_image, height_plausibility
from centerloc3d.calibration.lane_markings import (LaneLine, Segments, dash_comb, detect_marking_segments,
                                                   road_vanishing_point)
from centerloc3d.geometry import CameraModel

# a steep view of a motorway (6 m dashes, 12 m gaps, 3.75 m lanes), like BrnoCompSpeed's session 5
MOTORWAY_CAMERA = CameraModel(1500.0, 0.50, 0.35, 8.0, (1920, 1080))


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
    base = calibrate_image(image, mask, lane_width=3.5, dash=(3.0, 6.0)).result.camera
    wide = calibrate_image(image, mask, lane_width=3.85, dash=(3.3, 6.6)).result.camera
    assert wide.height / base.height == pytest.approx(1.1, rel=1e-3)
    assert wide.focal == pytest.approx(base.focal, rel=5e-3)  # the height prior's term moves it a little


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


def test_the_road_standard_is_chosen_by_the_fit_and_the_height_prior(draw_road):
    # a motorway seen steeply: with the 3 + 6 m prior the camera would stand 3.8 m high (implausible), so the
    # motorway standard (6 + 12 m, 3.75 m lanes) is chosen, and focal and height come out within 1 %
    image, mask = draw_road(MOTORWAY_CAMERA, lane_width=3.75, dash=6.0, gap=12.0)
    found = calibrate_image(image, mask)
    assert found.dash == (6.0, 12.0) and found.lane_width == 3.75
    assert [c.name for c in found.candidates] == ["road", "motorway"]
    cam = found.result.camera
    assert cam.focal == pytest.approx(MOTORWAY_CAMERA.focal, rel=0.01)
    assert cam.height == pytest.approx(MOTORWAY_CAMERA.height, rel=0.01)
    road = found.candidates[0].result.camera
    assert road.height < 4.5 and height_plausibility(road.height) < 0.2
    # a stated pattern is used as it is: with 3 + 6 m the same image fits a camera half as high, for which the
    # dividers two lanes apart are 3.75 m apart (why a height prior is needed to choose)
    stated = calibrate_image(image, mask, lane_width=3.75, dash=(3.0, 6.0))
    assert len(stated.candidates) == 1 and stated.dash == (3.0, 6.0)
    assert stated.result.camera.height == pytest.approx(0.5 * MOTORWAY_CAMERA.height, rel=0.02)


def test_the_first_road_standard_is_kept_when_both_fit(road_image):
    # the city road of the fixture: both standards fit the marks exactly and give plausible heights, so the
    # first one (3 + 6 m) is kept and the confidence is shared between them
    image, mask, true = road_image
    found = calibrate_image(image, mask)
    assert found.dash == (3.0, 6.0) and len(found.candidates) == 2
    both = calibrate_image(image, mask, lane_width=3.5, dash=(3.0, 6.0))
    assert found.result.camera.focal == pytest.approx(both.result.camera.focal, rel=1e-9)
    assert found.result.confidence < both.result.confidence


def test_a_dash_cut_by_the_mask_still_gives_its_period(draw_road):
    # the mask ends 40 m down the road: one whole dash and one cut by the mask's edge on each divider; the cut
    # dash's free end still measures the 18 m period (without it only the dash length would, biased by blur)
    image, mask = draw_road(MOTORWAY_CAMERA, lane_width=3.75, dash=6.0, gap=12.0, y_max=40.0)
    found = calibrate_image(image, mask, lane_width=3.75, dash=(6.0, 12.0))
    assert found.segments.clipped.any()
    assert found.result.periods_m.size >= 1
    np.testing.assert_allclose(found.result.periods_m, 18.0, rtol=0.01)
    cam = found.result.camera
    assert cam.focal == pytest.approx(MOTORWAY_CAMERA.focal, rel=0.02)
    assert cam.height == pytest.approx(MOTORWAY_CAMERA.height, rel=0.02)


def test_segments_flag_the_end_cut_by_the_mask():
    image = np.zeros((200, 300), np.uint8)
    image[100:104, 20:220] = 255  # a horizontal bar, cut by the mask at u = 150
    mask = np.zeros((200, 300), bool)
    mask[:, :150] = True
    seg = detect_marking_segments(image, mask, tophat_px=21)
    assert len(seg) == 1
    left = int(np.argmin(seg.ends[0, :, 0]))
    assert not seg.clipped_ends[0, left] and seg.clipped_ends[0, 1 - left] and seg.clipped[0]
    assert seg.lengths[0] == pytest.approx(130.0, abs=3.0)
    assert not detect_marking_segments(image, None, tophat_px=21).clipped.any()


def test_dash_comb_refuses_equal_dashes_and_gaps_seen_every_other_dash():
    # a 1.5 m + 1.5 m line: taking every other dash looks like a 1 : 4 pattern, the dashes half-way refuse it
    vp = np.array([500.0, -100.0])
    starts = 0.002 + 0.001 * np.arange(8)
    seg = pieces(vp, [(s + 0.0005, s) for s in starts])
    line = LaneLine(0.0, np.array([1.0, 0.0, -vp[0]]), seg)
    assert len(dash_comb(line, vp, period_ratio=4.0)) == 0
    assert len(dash_comb(line, vp, period_ratio=6.0)) == 0
    assert len(dash_comb(line, vp, period_ratio=2.0)) == 8


def test_road_vanishing_point_is_not_pulled_by_a_line_off_by_a_few_pixels():
    # eight lines through the vanishing point and one long line missing it by 15 px (a guard rail bent by the
    # lens): the robust refinement stays within 1 px where plain least squares would move several
    vp = np.array([900.0, -80.0])
    ends = []
    for angle in np.radians([-50, -35, -20, -8, 5, 18, 30, 45]):
        d = np.array([np.sin(angle), np.cos(angle)])
        ends.append([vp + d * 700.0, vp + d * 1000.0])
    d = np.array([np.sin(0.6), np.cos(0.6)])
    n = np.array([d[1], -d[0]])
    ends.append([vp + d * 300.0 + 15.0 * n, vp + d * 1600.0 + 15.0 * n])
    seg = Segments(np.array(ends), np.ones(len(ends)), np.ones(len(ends)))
    est, inl = road_vanishing_point(seg, seed=0, above_row=540.0)
    assert np.linalg.norm(est - vp) < 1.0
    assert inl[:8].all()


def test_calibrate_image_rejects_bad_priors_before_looking(road_image):
    image, mask, _ = road_image
    with pytest.raises(ValueError, match="lane width must be > 0"):
        calibrate_image(image, mask, lane_width=-1.0)
    with pytest.raises(ValueError, match="dash"):
        calibrate_image(image, mask, dash=(3.0, 0.0))
