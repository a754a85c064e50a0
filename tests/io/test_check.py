"""``check_dataset``: ``veh_loc_2d`` is checked against the projection of the 3D box centre."""
from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np

from centerloc3d.geometry import CameraModel, box_2d, box_vertices, projected_center
from centerloc3d.io import Annotation, DatasetLayout, ObjectLabel, read_annotation, write_annotation, write_calibration
from centerloc3d.io.check import check_dataset

CAMERA = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080))  # paper scene A


def write_dataset(root, centroid) -> DatasetLayout:
    """One image, one calibration and two objects (a near truck, a far car) with ``veh_loc_2d = centroid(v3, v2)``."""
    layout = DatasetLayout(root)
    write_calibration(CAMERA, layout.calibration("A"))
    layout.image("A_000000").parent.mkdir(parents=True, exist_ok=True)
    layout.image("A_000000").write_bytes(b"")  # exists; the header is not read (check_images=False)
    objs = []
    for center, dims, kind in [((3.5, 22.0, 1.6), (9.0, 2.5, 3.2), "Truck"), ((-3.9, 60.2, 0.73), (4.41, 1.79, 1.46), "Car")]:
        v3 = box_vertices(center, dims, 0.0)
        v2 = CAMERA.project(v3)
        objs.append(ObjectLabel(type=kind, bbox2d=box_2d(v2), vertex2d=v2, dims=np.array(dims),
                                perspective="right" if center[0] >= 0 else "left", base_point=v2[1], vertex3d=v3,
                                centroid2d=centroid(v3, v2)))
    write_annotation(Annotation(filename="JPEGImages/A_000000.jpg", calibfile="Calib/A.xml", size=(1920, 1080, 3),
                                objects=objs), layout.annotation("A_000000"))
    return layout


def test_projected_centre_passes_exactly(tmp_path):
    write_dataset(tmp_path, lambda v3, v2: projected_center(CAMERA, v3))
    report = check_dataset(tmp_path, tolerance_px=0.01, check_images=False)
    assert report.ok, report.errors
    assert report.max_centroid_px < 1e-6


def test_mean_of_projected_vertices_is_reported(tmp_path):
    # the old synthetic veh_loc_2d (mean of the 8 projected vertices) lies pixels off for the near, tall truck
    write_dataset(tmp_path, lambda v3, v2: v2.mean(0))
    report = check_dataset(tmp_path, tolerance_px=1.5, check_images=False)
    assert report.max_centroid_px > 1.5
    assert len(report.errors) == 1 and "object[0] veh_loc_2d lies" in report.errors[0], report.errors
    assert "projected box centre" in report.errors[0]


def test_reference_labels_pass_at_whole_pixel_tolerance(svld3d_dir):
    # real labels: vertex2d and veh_loc_2d are rounded to whole pixels; veh_loc_2d within 1.2 px of the projected centre
    report = check_dataset(svld3d_dir, tolerance_px=1.5)
    assert report.ok, report.errors
    assert 0.0 < report.max_centroid_px < 1.2


def test_reference_label_moved_veh_loc_2d_is_reported(svld3d_dir, tmp_path):
    root = tmp_path / "ref"
    shutil.copytree(svld3d_dir, root)
    path = root / "Annotations" / "session0_center_000000.xml"
    ann = read_annotation(path)
    moved = replace(ann.objects[0], centroid2d=ann.objects[0].centroid2d + (0.0, 3.0))
    write_annotation(replace(ann, objects=[moved]), path)
    report = check_dataset(root, tolerance_px=1.5)
    assert [e for e in report.errors if "veh_loc_2d" in e] == report.errors and len(report.errors) == 1
