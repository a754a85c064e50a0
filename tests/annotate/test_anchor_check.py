"""The label-only check of the size calibration's anchor (centerloc3d.annotate.anchor_check, scripts/size_anchor.py):
boxes whose rectangles are their own projections, boxes that look smaller than their labels around the same 2D
centroid, and the official labels of scene A's camera."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.annotate.anchor_check import anchor_check, label_boxes
from centerloc3d.geometry import CameraModel, box_2d, box_vertices, perspective_from_center, project_points
from centerloc3d.io.svld3d import ObjectLabel

ROOT = Path(__file__).resolve().parents[2]
CAMERA = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080))  # scene A's
# cars at 30-110 m where the official labels of the camera stand (x, y of the centre, m; the camera's foot is at the
# origin, the road along +y)
PLACES = [(9.0, 30.0), (12.0, 40.0), (19.0, 60.0), (0.0, 82.0), (18.0, 84.0), (20.0, 107.0)]
SIZE = np.array([4.4, 1.8, 1.5])


def _label(centre_xy, dims, rect_dims=None) -> ObjectLabel:
    """A road-aligned car label at ``centre_xy`` of size ``dims``; its rectangle that of a box of ``rect_dims``
    (default: its own) whose centre is on the ray through the label's 2D centroid, at half its height."""
    dims = np.asarray(dims, dtype=np.float64)
    v3 = box_vertices((*centre_xy, dims[2] / 2), dims, 0.0)
    v2 = project_points(CAMERA.P, v3)
    centroid = project_points(CAMERA.P, np.array([[*centre_xy, dims[2] / 2]]))[0]
    seen = v2
    if rect_dims is not None:
        rect_dims = np.asarray(rect_dims, dtype=np.float64)
        small = CAMERA.backproject(centroid[None], rect_dims[2] / 2)[0]
        seen = project_points(CAMERA.P, box_vertices(small, rect_dims, 0.0))
    return ObjectLabel(type="Car", bbox2d=box_2d(seen), vertex2d=v2, dims=dims,
                       perspective=str(perspective_from_center((*centre_xy, 0.0))), base_point=v2[1], vertex3d=None,
                       centroid2d=centroid)


def test_label_boxes_from_the_base_point_and_from_vertices():
    for xy in [*PLACES, (-1.0, 90.0)]:  # seen on the right side (x >= 0) and on the left
        label = _label(xy, SIZE)
        np.testing.assert_allclose(label_boxes(CAMERA, [label])[0], [*xy, 0.75, *SIZE, 0.0], atol=1e-6)
        label.vertex3d = box_vertices((*xy, 0.75), SIZE, 0.0)
        np.testing.assert_allclose(label_boxes(CAMERA, [label])[0], [*xy, 0.75, *SIZE, 0.0], atol=1e-9)
    assert label_boxes(CAMERA, []).shape == (0, 7)


def test_boxes_that_look_as_big_as_their_labels_need_no_calibration():
    r = anchor_check(CAMERA, [_label(xy, SIZE) for xy in PLACES])
    np.testing.assert_allclose(r["range_m"], [np.hypot(*xy) for xy in PLACES], rtol=1e-9)
    # the lift's size steps (0.02 of the prior's mean) and the prior's proportions are all that is left
    np.testing.assert_allclose(r["factors"], 1.0, atol=0.06)
    assert r["raw"]["iou"].min() > 0.8 and np.abs(r["raw"]["along_m"]).max() < 0.3
    for anchor in ("centroid", "bottom"):
        assert r[anchor]["iou"].min() > 0.8


def test_boxes_that_look_smaller_around_the_same_centroid_are_put_back_by_the_centroid_anchor():
    labels = [_label(xy, SIZE, rect_dims=0.9 * SIZE) for xy in PLACES]
    r = anchor_check(CAMERA, labels)
    np.testing.assert_allclose(r["factors"], 1 / 0.9, rtol=0.06)  # the look's shrink, undone
    # the bottom anchor keeps the small box's footprint (x, y): farther along the road, the more so the farther away
    np.testing.assert_allclose(r["bottom"]["along_m"], r["raw"]["along_m"], atol=1e-9)
    assert np.all(r["raw"]["along_m"] > 0.1) and r["raw"]["along_m"][-1] > r["raw"]["along_m"][0]
    # the centroid anchor re-places each box on the ray of its 2D centroid: back where the label is
    assert np.abs(r["centroid"]["along_m"]).max() < 0.3
    assert r["centroid"]["iou"].mean() > r["bottom"]["iou"].mean() + 0.05
    assert r["centroid"]["iou"].min() > 0.75


def test_no_label_of_the_type_is_an_error():
    with pytest.raises(ValueError, match="no Truck label"):
        anchor_check(CAMERA, [_label((0.0, 50.0), SIZE)], vehicle_type="Truck")


def test_scene_a_official_labels(svld3d_dir):
    """The 16 official car labels of scene A's excerpt (no image): the finding the default anchor rests on."""
    from centerloc3d.io.svld3d import read_calibration, read_flat_list

    camera = read_calibration(svld3d_dir / "Calib" / "session0_centre_calibParams.xml", (1920, 1080))
    objects = [o for _, _, objs in read_flat_list(svld3d_dir / "DATA2021_val_excerpt.txt") for o in objs]
    r = anchor_check(camera, objects)
    assert len(r["range_m"]) == 16
    # these labels are bigger than the cars look (width and height), about as long
    assert r["factors"][1] > 1.05 and r["factors"][2] > 1.02 and abs(r["factors"][0] - 1) < 0.05
    # the bottom anchor stands where the lifted box stood; the centroid anchor nearer the camera, on the same ray
    np.testing.assert_allclose(r["bottom"]["boxes"][:, :2], r["lifted"][:, :2], atol=1e-9)
    foot = camera.center
    for new, old in zip(r["centroid"]["boxes"][:, :3], r["lifted"][:, :3]):
        np.testing.assert_allclose(new - foot, (old - foot) * (new[2] - foot[2]) / (old[2] - foot[2]), atol=1e-6)
    assert np.median(np.abs(r["centroid"]["along_m"])) < np.median(np.abs(r["bottom"]["along_m"]))
    assert r["centroid"]["iou"].mean() > r["bottom"]["iou"].mean()


def test_the_script_prints_the_table(svld3d_dir):
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "size_anchor.py"), "--labels",
                          str(svld3d_dir / "DATA2021_val_excerpt.txt"), "--calib",
                          str(svld3d_dir / "Calib" / "session0_centre_calibParams.xml")],
                         capture_output=True, text=True, check=True).stdout
    assert out.startswith("16 cars of ") and " centroid: 3D IoU mean " in out and "   bottom: 3D IoU mean " in out
