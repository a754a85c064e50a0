"""Hand-drawn 2D boxes lifted to 3D labels (centerloc3d.annotate.lift, ``centerloc3d data lift``)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.annotate.lift import apparent_scale, lift_frame, lift_rectangle, write_lifted_root
from centerloc3d.geometry import CameraModel, box_vertices, project_points
from centerloc3d.io.check import check_dataset
from centerloc3d.io.svld3d import read_annotation, read_calibration, write_calibration
from vehicle_meshes.types import SIZE_PRIORS


@pytest.fixture
def camera(scene_camera) -> CameraModel:
    return scene_camera("A")


def rectangle_of(camera, centre, dims) -> list[float]:
    v2 = project_points(camera.P, box_vertices(centre, dims, 0.0))
    return [*v2.min(0), *v2.max(0)]


@pytest.mark.parametrize("centre_xy", [(8.0, 40.0), (8.3, 102.0), (21.0, 70.0), (-3.0, 25.0)])
def test_a_rectangle_of_a_mean_size_box_lifts_back_to_that_box(centre_xy, camera):
    dims = [p.truncated_mean for p in SIZE_PRIORS["Car"]]
    centre = [*centre_xy, dims[2] / 2]
    label = lift_frame(camera, [rectangle_of(camera, centre, dims)], ["Car"])[0]
    np.testing.assert_allclose(label.vertex3d.mean(0), centre, atol=1e-4)
    np.testing.assert_allclose(label.dims, dims)
    assert float(label.extra["lift_rms"]) < 1e-3
    np.testing.assert_allclose(label.vertex2d, project_points(camera.P, label.vertex3d), atol=1e-9)
    np.testing.assert_allclose(label.base_point, label.vertex2d[1])
    assert label.perspective == ("right" if centre_xy[0] >= 0 else "left")


def test_a_trucks_length_is_fitted_within_its_prior(camera):
    prior = SIZE_PRIORS["Truck"]
    dims = [12.0, prior[1].truncated_mean, prior[2].truncated_mean]
    centre = [10.0, 60.0, dims[2] / 2]
    label = lift_frame(camera, [rectangle_of(camera, centre, dims)], ["Truck"])[0]
    assert abs(label.dims[0] - 12.0) < 0.01
    np.testing.assert_allclose(label.vertex3d.mean(0), centre, atol=0.01)


def test_a_car_drawn_5_px_loose_moves_the_box_little(camera):
    """A by-eye rectangle (+-5 px at every edge) at 60 m: the box moves by well under a metre."""
    dims = [p.truncated_mean for p in SIZE_PRIORS["Car"]]
    centre = np.array([8.0, 60.0, dims[2] / 2])
    rect = np.array(rectangle_of(camera, centre, dims)) + [-5, -5, 5, 5]
    moved, _, rms = lift_rectangle(camera, rect, dims)
    assert np.linalg.norm(moved[:2] - centre[:2]) < 1.0
    assert rms > 1.0  # it cannot fit a rectangle 10 px too large exactly


@pytest.mark.parametrize("scale", [0.80, 1.0, 1.16])
def test_fit_scale_recovers_the_size_of_a_scaled_car_and_without_it_the_mean_size_misfits(scale, camera):
    mean = np.array([p.truncated_mean for p in SIZE_PRIORS["Car"]])
    centre = [21.0, 70.0, scale * mean[2] / 2]
    rect = rectangle_of(camera, centre, scale * mean)
    s, c, d, rms = apparent_scale(camera, rect, mean)
    assert s == pytest.approx(scale) and rms < 1e-3
    np.testing.assert_allclose(c, centre, atol=1e-4)
    np.testing.assert_allclose(d, scale * mean)
    label = lift_frame(camera, [rect], ["Car"], fit_scale=True)[0]
    np.testing.assert_allclose(label.dims, scale * mean)
    plain = lift_frame(camera, [rect], ["Car"])[0]
    assert (float(plain.extra["lift_rms"]) > 2.0) == (scale != 1.0)  # the mean size cannot fit a smaller/larger car


def test_bad_rectangles_are_refused(camera):
    with pytest.raises(ValueError, match="x2 > x1"):
        lift_rectangle(camera, [100, 100, 90, 120], [4.4, 1.8, 1.5])
    with pytest.raises(ValueError, match="above the horizon"):
        lift_rectangle(camera, [100, 0, 150, 2], [4.4, 1.8, 1.5])


def test_given_sizes_are_kept_and_must_be_one_per_rectangle(camera):
    dims = np.array([3.6, 1.7, 1.3])
    rect = rectangle_of(camera, [8.0, 50.0, 0.65], dims)
    (label,) = lift_frame(camera, [rect], ["Car"], fit_scale=True, dims=[dims])
    assert np.allclose(label.dims, dims)
    assert np.allclose(label.vertex3d.mean(0), [8.0, 50.0, 0.65], atol=1e-4)  # its own rectangle lifts back exactly
    with pytest.raises(ValueError, match="dims: 2 entries for 1 rectangles"):
        lift_frame(camera, [rect], ["Car"], dims=[dims, dims])


def test_the_official_car_from_its_hand_drawn_box(reference_dir):
    """scenes/labels/A_real_frames_2d.yaml's box of the one labelled car of the real SVLD-3D frame lifts to within
    0.5 m of its official 3D label, 102 m away."""
    from centerloc3d.metrics.hand_boxes import read_hand_boxes

    camera = read_calibration(reference_dir / "svld3d" / "Calib" / "session0_centre_calibParams.xml", (1920, 1080))
    official = read_annotation(reference_dir / "svld3d" / "Annotations" / "session0_center_000000.xml").objects[0]
    boxes = read_hand_boxes(Path(__file__).parents[2] / "scenes" / "labels" / "A_real_frames_2d.yaml")
    rects = boxes["session0_center_000000"]["vehicles"]
    official_rect = [*official.vertex2d.min(0), *official.vertex2d.max(0)]
    hand = max(rects, key=lambda r: -np.abs(np.asarray(r) - official_rect).sum())  # the hand box of that car
    label = lift_frame(camera, [hand], ["Car"])[0]
    assert np.linalg.norm(label.vertex3d.mean(0)[:2] - official.vertex3d.mean(0)[:2]) < 0.5


def test_the_lifted_root_is_a_valid_svld3d_root_and_the_cli_writes_it(tmp_path, camera):
    import cv2
    import yaml

    dims = [p.truncated_mean for p in SIZE_PRIORS["Car"]]
    rects = [rectangle_of(camera, [x, y, dims[2] / 2], dims) for x, y in ((6.0, 40.0), (10.0, 70.0))]
    images = tmp_path / "frames"
    images.mkdir()
    cv2.imwrite(str(images / "f1.png"), np.full((1080, 1920, 3), 128, np.uint8))
    boxes = tmp_path / "boxes.yaml"
    ignore = [[100.0, 50.0, 180.5, 90.0]]
    boxes.write_text(yaml.safe_dump({"f1": {"vehicles": [[*map(float, r), "Car"] for r in rects], "ignore": ignore}}))
    counts = write_lifted_root(boxes, images, camera, tmp_path / "root")
    assert counts == {"f1": 2}
    np.testing.assert_array_equal(read_annotation(tmp_path / "root" / "Annotations" / "f1.xml").ignore, ignore)
    report = check_dataset(tmp_path / "root", tolerance_px=1e-6)
    assert report.ok, report.errors
    assert (tmp_path / "root" / "ImageSets" / "Main" / "all.txt").read_text() == "f1\n"
    with pytest.raises(ValueError, match="no boxes for frame"):
        write_lifted_root(boxes, images, camera, tmp_path / "other", ["f2"])
    calib = tmp_path / "camera.xml"
    write_calibration(camera, calib)
    cli = Path(sys.executable).with_name("centerloc3d")
    run = subprocess.run([str(cli), "data", "lift", str(boxes), "--images", str(images), "--calib", str(calib),
                          "--out", str(tmp_path / "cli_root")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "2 labels in 1 frames" in run.stdout
    a = read_annotation(tmp_path / "root" / "Annotations" / "f1.xml")
    b = read_annotation(tmp_path / "cli_root" / "Annotations" / "f1.xml")
    np.testing.assert_allclose(a.objects[0].vertex3d, b.objects[0].vertex3d, atol=1e-6)
    missing = subprocess.run([str(cli), "data", "lift", str(boxes), "--images", str(images), "--calib",
                              str(tmp_path / "nope.xml"), "--out", str(tmp_path / "x")], capture_output=True, text=True)
    assert missing.returncode == 1 and "nope.xml" in missing.stderr
