"""iou3d / iou_bev / iou2d: hand cases, the yaw convention, and a Monte-Carlo reference for arbitrary yaws."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from centerloc3d.metrics import iou2d, iou3d, iou_bev
from centerloc3d.metrics.polygon import clip_convex, polygon_area


def box(x=0.0, y=0.0, z=0.75, l=4.0, w=2.0, h=1.5, yaw=0.0):
    return np.array([[x, y, z, l, w, h, yaw]], dtype=np.float64)


def inside(points, b):
    """Points ``(S, 3)`` inside box ``b (7,)``, from the convention itself: heading (-sin yaw, cos yaw)."""
    head = np.array([-math.sin(b[6]), math.cos(b[6])])
    right = np.array([head[1], -head[0]])
    rel = points[:, :2] - b[:2]
    return (np.abs(rel @ head) <= b[3] / 2) & (np.abs(rel @ right) <= b[4] / 2) & (np.abs(points[:, 2] - b[2]) <= b[5] / 2)


def monte_carlo_iou(a, b, n=200_000, seed=0, bev=False):
    """IoU by uniform sampling of the axis-aligned box enclosing both (independent of polygon clipping)."""
    r = 0.5 * max(math.hypot(a[3], a[4]), math.hypot(b[3], b[4]))
    lo = np.array([min(a[0], b[0]) - r, min(a[1], b[1]) - r, min(a[2] - a[5] / 2, b[2] - b[5] / 2)])
    hi = np.array([max(a[0], b[0]) + r, max(a[1], b[1]) + r, max(a[2] + a[5] / 2, b[2] + b[5] / 2)])
    pts = np.random.default_rng(seed).uniform(lo, hi, (n, 3))
    if bev:  # ignore heights: put every point at both centres' heights
        a, b = a.copy(), b.copy()
        a[2] = b[2] = 0.0
        a[5] = b[5] = 1.0
        pts[:, 2] = 0.0
    ia, ib = inside(pts, a), inside(pts, b)
    union = np.count_nonzero(ia | ib)
    return np.count_nonzero(ia & ib) / union if union else 0.0


def test_identical_boxes_have_iou_one():
    for yaw in (0.0, 0.3, -1.2, math.pi / 2, 2.9):
        b = box(3.0, 40.0, yaw=yaw)
        assert iou3d(b, b)[0, 0] == pytest.approx(1.0, abs=1e-12)
        assert iou_bev(b, b)[0, 0] == pytest.approx(1.0, abs=1e-12)


def test_disjoint_boxes_have_iou_zero():
    assert iou3d(box(), box(x=10.0))[0, 0] == 0.0
    assert iou3d(box(), box(z=5.0))[0, 0] == 0.0  # same footprint, no vertical overlap
    assert iou_bev(box(), box(z=5.0))[0, 0] == pytest.approx(1.0)
    assert iou3d(box(), box(x=2.0))[0, 0] == 0.0  # touching sides (w = 2): zero-area intersection


def test_half_overlap_along_y_is_one_third():
    # l = 4 along +y at yaw 0, shifted by 2: intersection 2*w*h, union 2 * 4*w*h - 2*w*h -> 2 / 6
    assert iou3d(box(), box(y=2.0))[0, 0] == pytest.approx(1 / 3, abs=1e-12)
    # the same along z: shift by h / 2
    assert iou3d(box(), box(z=0.75 + 0.75))[0, 0] == pytest.approx(1 / 3, abs=1e-12)
    # and along x for a box turned by 90 degrees (its length now runs along x)
    assert iou3d(box(yaw=math.pi / 2), box(x=2.0, yaw=math.pi / 2))[0, 0] == pytest.approx(1 / 3, abs=1e-12)


def test_square_turned_by_90_degrees_is_the_same_box():
    sq = box(1.0, 2.0, l=3.0, w=3.0, yaw=0.2)
    assert iou3d(sq, sq + [0, 0, 0, 0, 0, 0, math.pi / 2])[0, 0] == pytest.approx(1.0, abs=1e-12)
    b = box(yaw=0.4)
    assert iou3d(b, b + [0, 0, 0, 0, 0, 0, math.pi])[0, 0] == pytest.approx(1.0, abs=1e-12)  # heading reversed


def test_squares_at_45_degrees_overlap_in_a_regular_octagon():
    # 2x2 squares, one turned by 45 degrees: each corner of one cuts a right isosceles triangle of
    # height sqrt2 - 1 (area (sqrt2 - 1)^2) -> intersection 4 - 4 (sqrt2 - 1)^2 = 8 (sqrt2 - 1)
    inter = 8 * (math.sqrt(2) - 1)
    expected = inter / (8 - inter)
    a, b = box(l=2.0, w=2.0, h=1.0, z=0.5), box(l=2.0, w=2.0, h=1.0, z=0.5, yaw=math.pi / 4)
    assert iou3d(a, b)[0, 0] == pytest.approx(expected, abs=1e-12)
    assert iou_bev(a, b)[0, 0] == pytest.approx(expected, abs=1e-12)


def test_yaw_convention_heading_is_minus_sin_cos():
    # a long thin box at yaw = +45 deg heads to (-1, 1) / sqrt2: it covers a small cube at (-3, 3), not one at (3, 3)
    stick = box(l=10.0, w=0.5, h=1.0, z=0.5, yaw=math.pi / 4)
    cube_left, cube_right = box(-3.0, 3.0, 0.5, 0.2, 0.2, 1.0), box(3.0, 3.0, 0.5, 0.2, 0.2, 1.0)
    assert iou3d(stick, cube_left)[0, 0] > 0
    assert iou3d(stick, cube_right)[0, 0] == 0.0
    # yaw = 90 deg heads along -x: a 4 x 1 box then covers a 1 x 1 square at x = -1.5 entirely -> IoU 1/4
    assert iou_bev(box(l=4.0, w=1.0, yaw=math.pi / 2), box(-1.5, 0.0, l=1.0, w=1.0))[0, 0] == pytest.approx(0.25)


def test_symmetry_and_rigid_motion_invariance():
    rng = np.random.default_rng(3)
    a = np.column_stack([rng.uniform(-2, 2, (5, 3)), rng.uniform(1, 5, (5, 3)), rng.uniform(-math.pi, math.pi, 5)])
    b = np.column_stack([rng.uniform(-2, 2, (4, 3)), rng.uniform(1, 5, (4, 3)), rng.uniform(-math.pi, math.pi, 4)])
    ref = iou3d(a, b)
    assert ref.shape == (5, 4)
    np.testing.assert_allclose(iou3d(b, a), ref.T, atol=1e-12)
    # turn both sets about the vertical axis and translate them: IoU unchanged
    t = 0.7
    rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])

    def move(x):
        y = x.copy()
        y[:, :2] = x[:, :2] @ rot.T + [5.0, -3.0]
        y[:, 2] += 1.0
        y[:, 6] += t
        return y

    np.testing.assert_allclose(iou3d(move(a), move(b)), ref, atol=1e-10)
    # mirror x -> -x (yaw -> -yaw)
    ma, mb = a * [-1, 1, 1, 1, 1, 1, -1], b * [-1, 1, 1, 1, 1, 1, -1]
    np.testing.assert_allclose(iou3d(ma, mb), ref, atol=1e-10)


def test_matches_monte_carlo_on_a_batch_with_far_pairs():
    rng = np.random.default_rng(7)
    n = 6
    a = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(0, 1, n),
                         rng.uniform(1, 6, n), rng.uniform(1, 3, n), rng.uniform(1, 3, n), rng.uniform(-4, 4, n)])
    b = a[::-1] + np.column_stack([rng.normal(0, 1, (n, 3)), np.zeros((n, 3)), rng.normal(0, 1, n)])
    b[0, :2] += 50.0  # far away: skipped by the circle test
    got, got_bev = iou3d(a, b), iou_bev(a, b)
    assert got[:, 0].max() == 0.0
    for i in range(n):
        for j in range(1, n, 2):
            assert got[i, j] == pytest.approx(monte_carlo_iou(a[i], b[j], 100_000, seed=i * n + j), abs=0.01)
            assert got_bev[i, j] == pytest.approx(monte_carlo_iou(a[i], b[j], 100_000, seed=i + j, bev=True), abs=0.01)


box_strategy = st.tuples(
    st.floats(-2, 2), st.floats(-2, 2), st.floats(-0.5, 0.5),  # centre
    st.floats(0.5, 6), st.floats(0.5, 3), st.floats(0.5, 2),  # l, w, h
    st.floats(-2 * math.pi, 2 * math.pi),  # yaw
)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_strategy, box_strategy)
def test_arbitrary_yaws_match_monte_carlo(a, b):
    a, b = np.array(a), np.array(b)
    got = iou3d(a[None], b[None])[0, 0]
    assert 0.0 <= got <= 1.0
    assert got == pytest.approx(monte_carlo_iou(a, b), abs=0.01)


def test_iou2d_hand_cases_and_agreement_with_axis_aligned_bev():
    r = np.array([[0.0, 0.0, 10.0, 10.0]])
    assert iou2d(r, r)[0, 0] == 1.0
    assert iou2d(r, r + [5, 0, 0, 0])[0, 0] == pytest.approx(50 / 150)
    assert iou2d(r, r + [10, 0, 0, 0])[0, 0] == 0.0  # touching
    assert iou2d(r, [[2.0, 3.0, 4.0, 5.0]])[0, 0] == pytest.approx(20 / 100)  # contained
    rng = np.random.default_rng(1)
    rects = np.column_stack([rng.uniform(0, 20, (8, 2)), rng.uniform(1, 10, (8, 2))])
    # a rectangle (left, top, width, height) is the footprint of a yaw-0 box with l (along y) = height
    as_boxes = np.column_stack([rects[:, 0] + rects[:, 2] / 2, rects[:, 1] + rects[:, 3] / 2, np.zeros(8),
                                rects[:, 3], rects[:, 2], np.ones(8), np.zeros(8)])
    np.testing.assert_allclose(iou2d(rects, rects[::-1]), iou_bev(as_boxes, as_boxes[::-1]), atol=1e-12)


def test_shapes_empty_inputs_and_validation():
    assert iou3d(np.zeros((0, 7)), box()).shape == (0, 1)
    assert iou3d(box(), []).shape == (1, 0)
    assert iou2d(np.zeros((3, 4)), np.zeros((0, 4))).shape == (3, 0)
    with pytest.raises(ValueError, match=r"\(2, 6\)"):
        iou3d(np.zeros((2, 6)), box())
    with pytest.raises(ValueError, match=r"\(7,\)"):
        iou3d(np.zeros(7), box())
    with pytest.raises(ValueError, match=">= 0"):
        iou3d(box(l=-1.0), box())
    with pytest.raises(ValueError, match="finite"):
        iou_bev(box(x=np.nan), box())
    assert iou3d(box(l=0.0), box(l=0.0))[0, 0] == 0.0  # empty union: 0 by definition


def test_polygon_clipping_of_squares():
    sq = np.array([[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]])
    poly, n = clip_convex(sq, sq + [1.0, 1.0])
    assert polygon_area(poly, n)[0] == pytest.approx(1.0)
    poly, n = clip_convex(sq, sq + [3.0, 0.0])
    assert polygon_area(poly, n)[0] == 0.0
    assert polygon_area(sq, np.array([4]))[0] == pytest.approx(4.0)  # counter-clockwise: positive
