"""Rendered instance masks against the labels' boxes, at the pixel-centre convention, tight enough to catch a 0.5 px slip.

For every fully visible vehicle (visibility 1, truncation 0) of 8 generated
frames of a paper scene at its full resolution, the pixels of its instance
mask (``Masks/{id}.png``, value k = k-th object of the XML) are compared with
the convex hull of its 8 vertices (``vertex3d`` projected with the scene's
camera) rasterised HERE, independently of :mod:`simgen.labels`: a pixel
belongs to the polygon when its centre, at integer coordinates (OpenCV's and
the camera model's convention: the centre of pixel column i, row j is
(i, j)), lies inside every edge's half-plane. A renderer or label off by half
a pixel (e.g. pixel centres at i + 0.5) moves every mask by 0.5 px against
its polygon: the test shifts the polygons by 0.5 px to show that its
thresholds catch that.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.io.svld3d import DatasetLayout, read_annotation
from centerloc3d.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
FRAMES = 8
MIN_IOU = 0.99            # per vehicle
MAX_MEAN_OFFSET = 0.1     # px, per axis: |mean over vehicles of (mask centroid - polygon centroid)|


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain: the hull's vertices ``(K, 2)`` in order (collinear points dropped)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=np.float64)))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def rasterize_at_pixel_centres(polygon: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    """Boolean ``(y1 - y0, x1 - x0)``: pixel (column i, row j) is in when the point (i, j) is inside the convex
    ``polygon`` (either orientation; points on an edge count as inside)."""
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    a, b = polygon, np.roll(polygon, -1, axis=0)
    orient = np.sign(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))
    inside = np.ones(xs.shape, dtype=bool)
    for (ax, ay), (bx, by) in zip(a, b):
        inside &= orient * ((bx - ax) * (ys - ay) - (by - ay) * (xs - ax)) >= 0
    return inside


def test_the_rasteriser_puts_pixel_centres_at_integers():
    # the square [0.5, 3.5]^2 holds the centres 1, 2, 3 of each axis; [0, 3]^2 holds 0..3 (edges included)
    r = rasterize_at_pixel_centres(np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 3.5], [0.5, 3.5]]), 0, 0, 5, 5)
    expected = np.zeros((5, 5), bool)
    expected[1:4, 1:4] = True
    np.testing.assert_array_equal(r, expected)
    tri = np.array([[0.0, 0.0], [0.0, 4.0], [4.0, 0.0]])  # clockwise on screen: x + y <= 4 over x, y >= 0
    assert rasterize_at_pixel_centres(tri, 0, 0, 6, 6).sum() == 15
    # and OpenCV agrees on that convention: fillConvexPoly of the square with 8 fractional bits
    img = np.zeros((5, 5), np.uint8)
    sq = np.round(np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 3.5], [0.5, 3.5]]) * 256).astype(np.int32)
    cv2.fillConvexPoly(img, sq, 1, lineType=cv2.LINE_8, shift=8)
    assert img[1:4, 1:4].all() and img[0].sum() == 0 and img[:, 0].sum() == 0
    assert convex_hull(np.array([[0, 0], [2, 0], [1, 1], [2, 2], [0, 2], [1, 0]])).tolist() == \
        [[0, 0], [2, 0], [2, 2], [0, 2]]


@pytest.fixture(scope="module", params=["A", "edge_pan0"])
def vehicles(request, tmp_path_factory):
    """``(scene name, [(mask pixels (columns (M,), rows (M,)), polygon (K, 2))])`` of the fully visible vehicles
    of 8 frames."""
    from simgen.dataset import generate

    name = request.param
    scene_file = ROOT / "scenes" / f"{name}.yaml"
    out = tmp_path_factory.mktemp(f"rvl_{name}") / "data"
    generate(scene_file, FRAMES, out, seed=11, masks=True, progress=False)
    P = load_scene(scene_file).camera_model().P
    layout = DatasetLayout(out)
    found = []
    for iid in layout.annotation_ids():
        ann = read_annotation(layout.annotation(iid))
        masks = cv2.imread(str(out / "Masks" / f"{iid}.png"), cv2.IMREAD_UNCHANGED)
        assert masks.dtype == np.uint16 and masks.shape == (ann.size[1], ann.size[0])
        for k, obj in enumerate(ann.objects, 1):
            if float(obj.extra["visibility"]) < 1.0 or float(obj.extra["truncation"]) > 0.0:
                continue
            h = np.column_stack([obj.vertex3d, np.ones(8)]) @ P.T
            v2 = h[:, :2] / h[:, 2:]
            assert np.abs(v2 - obj.vertex2d).max() < 1e-3  # the XML's vertex2d (4 decimals) is this projection
            found.append((np.nonzero(masks == k)[::-1], convex_hull(v2)))
    assert len(found) >= 20, f"{name}: only {len(found)} fully visible vehicles in {FRAMES} frames"
    return name, found


def agreement(vehicles, shift=(0.0, 0.0)):
    """``(per-vehicle IoU (N,), mean over vehicles of mask centroid - polygon centroid (2,) px)`` with the
    polygons moved by ``shift`` (px)."""
    ious, offsets = [], []
    for (mx, my), polygon in vehicles:
        poly = polygon + np.asarray(shift, dtype=np.float64)
        # a window holding both the polygon and every pixel of the mask (the vehicles are not truncated)
        x0 = int(min(mx.min(), np.floor(poly[:, 0].min()))) - 1
        y0 = int(min(my.min(), np.floor(poly[:, 1].min()))) - 1
        x1 = int(max(mx.max(), np.ceil(poly[:, 0].max()))) + 2
        y1 = int(max(my.max(), np.ceil(poly[:, 1].max()))) + 2
        own = rasterize_at_pixel_centres(poly, x0, y0, x1, y1)
        win = np.zeros_like(own)
        win[my - y0, mx - x0] = True
        ious.append((own & win).sum() / (own | win).sum())
        ry, rx = np.nonzero(own)
        offsets.append((mx.mean() - (rx.mean() + x0), my.mean() - (ry.mean() + y0)))
    return np.array(ious), np.mean(offsets, axis=0)


def passes(ious, offset) -> bool:
    return bool(ious.min() >= MIN_IOU and np.all(np.abs(offset) <= MAX_MEAN_OFFSET))


def test_masks_match_the_labelled_boxes_at_pixel_centres(vehicles):
    name, found = vehicles
    ious, offset = agreement(found)
    assert ious.min() >= MIN_IOU, (name, np.sort(ious)[:5])
    assert np.all(np.abs(offset) <= MAX_MEAN_OFFSET), (name, offset)
    assert passes(ious, offset)


@pytest.mark.parametrize("shift", [(0.5, 0.0), (0.0, 0.5), (-0.5, 0.0)])
def test_the_comparison_detects_a_half_pixel_slip(vehicles, shift):
    name, found = vehicles
    ious, offset = agreement(found, shift)
    assert not passes(ious, offset), (name, shift, ious.min(), offset)
    # it measures the slip: the masks now sit 0.5 px from their polygons, against the shift
    np.testing.assert_allclose(offset, -np.asarray(shift), atol=MAX_MEAN_OFFSET)
    assert ious.min() < MIN_IOU
