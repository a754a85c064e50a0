"""KITTI / Rope3D <-> SVLD-3D on fixtures written from analytic boxes seen by cameras defined here.

The fixtures are built without the converter's code: world boxes (centre,
l w h, yaw) of known cameras (``CameraModel``), their corners by hand, the
KITTI values by the formulas of the format (camera coordinates R (X - C),
Rope3D's tilt as scipy's rotation vector, ``ry = atan2(-z, x)`` of the
untilted heading), the 2D boxes as the clipped rectangle of the projected
corners.
"""
import csv
import math
import os
from itertools import product

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from centerloc3d.geometry import CameraModel
from centerloc3d.io.check import check_dataset
from centerloc3d.io.files import DataFormatError
from centerloc3d.io.kitti import read_calib, read_denorm, read_labels
from centerloc3d.io.kitti_export import convert_to_kitti
from centerloc3d.io.kitti_import import convert_to_svld3d, format_import_report
from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration

SIZE = (1920, 1080)
# Rope3D-like roadside cameras (world = the converter's frame: pan 0, y along the view on the road)
ROPE_CAMS = {"rope_a": CameraModel(1200.0, 0.3, 0.0, 6.5, SIZE),
             "rope_b": CameraModel(1400.0, 0.22, 0.0, 7.2, SIZE, principal_point=(950.0, 530.0), roll=0.03),
             "rope_c": CameraModel(1100.0, 0.35, 0.0, 5.8, SIZE)}
# (type, centre x, y, l, w, h, yaw): z = h / 2 (on the road)
ROPE_BOXES = [("Car", 3.0, 25.0, 4.5, 1.8, 1.5, 0.0), ("van", -4.0, 35.0, 5.1, 2.0, 2.1, 0.4),
              ("Truck", 6.0, 50.0, 9.0, 2.5, 3.2, math.pi - 0.1), ("Bus", -7.0, 60.0, 11.5, 2.7, 3.0, -1.2),
              ("Pedestrian", 1.0, 15.0, 0.6, 0.6, 1.7, 0.0), ("Car", -9.5, 12.0, 4.2, 1.8, 1.4, 2.5)]


def hand_corners(x, y, l, w, h, yaw):
    """``(8, 3)`` corners of an upright box standing on z = 0 (any order)."""
    head, right = np.array([-math.sin(yaw), math.cos(yaw), 0.0]), np.array([math.cos(yaw), math.sin(yaw), 0.0])
    c = np.array([x, y, 0.0])
    return np.array([c + a * l / 2 * head + b * w / 2 * right + [0, 0, z] for a, b, z in product((-1, 1), (-1, 1), (0, h))])


def kitti_values(cam: CameraModel, box):
    """``(location, hwl, ry, bbox)`` of a world box by the format's formulas (Rope3D tilt; identity when up = -y)."""
    _, x, y, l, w, h, yaw = box
    R, C = cam.R, cam.center
    up = R[:, 2]
    o = np.array([0.0, -1.0, 0.0])
    axis = np.cross(o, up)
    G = np.eye(3)
    if np.linalg.norm(axis) > 1e-15:
        G = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.acos(float(o @ up))).as_matrix()
    loc = R @ (np.array([x, y, 0.0]) - C)
    local = G.T @ (R @ np.array([-math.sin(yaw), math.cos(yaw), 0.0]))
    ry = math.atan2(-local[2], local[0])
    uv = cam.project(hand_corners(x, y, l, w, h, yaw))
    lo, hi = np.clip(uv.min(0), 0, np.subtract(cam.image_size, 1)), np.clip(uv.max(0), 0, np.subtract(cam.image_size, 1))
    return loc, np.array([h, w, l]), ry, np.concatenate([lo, hi])


def label_text(cam, boxes, bbox_shift=None):
    lines = []
    for k, box in enumerate(boxes):
        loc, hwl, ry, bbox = kitti_values(cam, box)
        if bbox_shift and k in bbox_shift:
            bbox = bbox + bbox_shift[k]
        alpha = math.atan2(math.sin(ry - math.atan2(loc[0], loc[2])), math.cos(ry - math.atan2(loc[0], loc[2])))
        nums = [0.0, k % 3, alpha, *bbox, *hwl, *loc, ry]
        lines.append(f"{box[0]} {nums[0]:.2f} {int(nums[1])} " + " ".join(f"{v:.6f}" for v in nums[2:]))
    lines.append("DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10")
    return "\n".join(lines) + "\n"


def p2_of(cam):
    return np.hstack([cam.K, np.zeros((3, 1))])


def _p2_line(P2):
    return "P2: " + " ".join(f"{v:.12e}" for v in np.asarray(P2).ravel())


@pytest.fixture(scope="module")
def rope3d(tmp_path_factory):
    """Rope3D layout: training/{label_2,calib,denorm}, training-image_2, and one validation frame."""
    root = tmp_path_factory.mktemp("rope3d")
    image = np.zeros((SIZE[1], SIZE[0], 3), np.uint8)
    for fid, cam in ROPE_CAMS.items():
        split = "validation" if fid == "rope_c" else "training"
        d = root / split
        for sub in ("label_2", "calib", "denorm"):
            (d / sub).mkdir(parents=True, exist_ok=True)
        shift = {1: np.array([-3.0, 0.0, 0.0, 0.0])} if fid == "rope_b" else None  # one labelled box 3 px wider
        (d / "label_2" / f"{fid}.txt").write_text(label_text(cam, ROPE_BOXES, shift))
        (d / "calib" / f"{fid}.txt").write_text(_p2_line(p2_of(cam)) + "\n")
        (d / "denorm" / f"{fid}.txt").write_text(" ".join(f"{v:.12f}" for v in (*cam.R[:, 2], cam.height)) + "\n")
        (root / f"{split}-image_2").mkdir(exist_ok=True)
        cv2.imwrite(str(root / f"{split}-image_2" / f"{fid}.jpg"), image)
    return root


@pytest.fixture(scope="module")
def rope3d_svld(rope3d, tmp_path_factory):
    out = tmp_path_factory.mktemp("rope_svld") / "data"
    return out, convert_to_svld3d(rope3d, out, source="rope3d")


def _same_points(a, b, tol):
    return np.linalg.norm(np.asarray(a)[:, None] - np.asarray(b)[None], axis=-1).min(axis=1).max() < tol


def test_rope3d_converts_to_the_cameras_and_boxes_it_was_written_from(rope3d_svld):
    out, report = rope3d_svld
    assert report.frames == 3 and dict(report.objects) == {"Car": 9, "Truck": 3, "Bus": 3}
    assert dict(report.skipped) == {"Pedestrian": 3, "DontCare": 3} and report.behind_camera == 0
    assert report.splits == {"train": 2, "val": 1, "trainval": 3}
    layout = DatasetLayout(out)
    for fid, cam in ROPE_CAMS.items():
        got = read_calibration(layout.calibration(fid), SIZE)
        pts = np.array([[0.0, 10.0, 0.0], [5.0, 40.0, 2.0], [-8.0, 70.0, 0.5]])
        assert np.abs(got.project(pts) - cam.project(pts)).max() < 1e-6
        ann = read_annotation(layout.annotation(fid))
        assert layout.resolve_image(ann).is_file() and ann.size == (1920, 1080, 3)
        vehicles = [b for b in ROPE_BOXES if b[0] != "Pedestrian"]
        assert [o.type for o in ann.objects] == ["Car", "Car", "Truck", "Bus", "Car"]
        assert [o.extra["source_type"] for o in ann.objects] == ["Car", "van", "Truck", "Bus", "Car"]
        for obj, box in zip(ann.objects, vehicles):
            assert _same_points(obj.vertex3d, hand_corners(*box[1:]), 1e-5)
            assert np.allclose(obj.dims, box[3:6]) and obj.perspective == ("right" if box[1] >= 0 else "left")
            assert np.array_equal(obj.base_point, obj.vertex2d[1])
            assert math.cos(float(obj.extra["yaw"]) - box[6]) == pytest.approx(1.0, abs=1e-10)
    assert check_dataset(out, tolerance_px=1e-3, tolerance_m=1e-4).ok


def test_the_2d_box_report_finds_the_one_widened_label(rope3d_svld):
    out, report = rope3d_svld
    rows = list(csv.DictReader((out / "convert_box2d.csv").open()))
    assert len(rows) == 15
    d = sorted(float(r["max_px"]) for r in rows)
    assert d[-1] == pytest.approx(3.0, abs=0.01) and d[-2] < 0.01  # the rest: the labels' 2-decimal rounding
    worst = max(rows, key=lambda r: float(r["max_px"]))
    assert (worst["frame"], worst["line"], worst["source_type"]) == ("rope_b", "2", "van")
    assert float(worst["d_left"]) == pytest.approx(3.0, abs=0.01)
    text = format_import_report(report)
    assert "over 15 vehicles: median 0.00, max 3.00 (rope_b line 2)" in text and "Pedestrian 3" in text


def test_rope3d_round_trips_through_svld3d(rope3d, rope3d_svld, tmp_path):
    out, _ = rope3d_svld
    back = tmp_path / "kitti"
    report = convert_to_kitti(out, back)
    assert report.frames == 3 and report.splits["val"] == 1
    for fid, cam in ROPE_CAMS.items():
        split = "validation" if fid == "rope_c" else "training"
        src = [o for o in read_labels(rope3d / split / "label_2" / f"{fid}.txt") if o.type not in ("Pedestrian", "DontCare")]
        got = read_labels(back / "training" / "label_2" / f"{fid}.txt")
        assert [o.type for o in got] == [o.type for o in src]
        for a, b in zip(src, got):
            assert np.allclose(b.location, a.location, atol=2e-6) and np.allclose(b.dims, a.dims, atol=1e-9)
            assert math.cos(b.rotation_y - a.rotation_y) == pytest.approx(1.0, abs=1e-10)
            assert (b.occluded, b.truncated) == (a.occluded, a.truncated)
            assert b.alpha == pytest.approx(a.alpha, abs=2e-6) or abs(abs(b.alpha - a.alpha) - 2 * math.pi) < 2e-6
        assert np.allclose(read_calib(back / "training" / "calib" / f"{fid}.txt")["P2"], p2_of(cam), atol=1e-8)
        assert np.allclose(read_denorm(back / "training" / "denorm" / f"{fid}.txt"), [*cam.R[:, 2], cam.height], atol=1e-10)
        assert (back / "training" / "image_2" / f"{fid}.jpg").is_file()
    # the written 2D boxes are the projected 3D boxes' rectangles: the end-to-end report is ~0
    assert max(r.max_px for r in report.rows) < 0.01


# --------------------------------------------------------------------------- plain KITTI
KITTI_P2 = np.array([[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791], [0, 0, 1, 0.002745884]])
KITTI_SIZE = (1242, 375)


def _kitti_line(t, loc, hwl, ry, bbox):
    return f"{t} 0.00 0 0.000000 " + " ".join(f"{v:.6f}" for v in (*bbox, *hwl, *loc, ry))


@pytest.fixture(scope="module")
def kitti(tmp_path_factory):
    """KITTI layout: training/{label_2,calib,image_2(png)}; three cars, bottoms at y 1.65, 1.65, 1.60, a cyclist at 1.65."""
    root = tmp_path_factory.mktemp("kitti")
    d = root / "training"
    for sub in ("label_2", "calib", "image_2"):
        (d / sub).mkdir(parents=True)
    boxes = [("Car", [2.0, 1.65, 15.0], [1.5, 1.7, 4.0], 0.3), ("Van", [-4.0, 1.65, 25.0], [2.0, 1.9, 5.0], -1.2),
             ("Car", [1.0, 1.60, 40.0], [1.4, 1.6, 3.8], 2.9), ("Cyclist", [0.5, 1.65, 8.0], [1.7, 0.6, 1.8], 0.0)]
    lines = [_kitti_line(t, loc, hwl, ry, [100.0, 100.0, 200.0, 200.0]) for t, loc, hwl, ry in boxes]
    (d / "label_2" / "000000.txt").write_text("\n".join(lines) + "\n")
    (d / "calib" / "000000.txt").write_text(_p2_line(KITTI_P2) + "\nR0_rect: 1 0 0 0 1 0 0 0 1\n")
    cv2.imwrite(str(d / "image_2" / "000000.png"), np.full((KITTI_SIZE[1], KITTI_SIZE[0], 3), 90, np.uint8))
    return root, boxes


def test_kitti_takes_the_level_plane_at_the_median_bottom_and_round_trips(kitti, tmp_path):
    root, boxes = kitti
    out = tmp_path / "svld"
    report = convert_to_svld3d(root, out, source="kitti")
    C2 = -np.linalg.solve(KITTI_P2[:, :3], KITTI_P2[:, 3])
    assert report.heights == [pytest.approx(1.65 - C2[1], abs=1e-12)]  # the median bottom y (all types), 1.65
    cam = read_calibration(out / "Calib" / "000000.xml", KITTI_SIZE)
    assert cam.image_size == KITTI_SIZE and cv2.imread(str(out / "JPEGImages" / "000000.jpg")).shape == (375, 1242, 3)
    ann = read_annotation(out / "Annotations" / "000000.xml")
    assert [o.type for o in ann.objects] == ["Car", "Car", "Car"] and dict(report.skipped) == {"Cyclist": 1}
    assert report.max_off_plane_m == pytest.approx(0.05, abs=1e-9)
    # world bottom centre of box 0 = camera (x, z) offset from the foot, at height 1.65 - 1.65
    foot = C2 + [0.0, 1.65 - C2[1], 0.0]
    b0 = ann.objects[0].vertex3d[:4].mean(0)
    assert np.allclose(b0, [2.0 - foot[0], 15.0 - foot[2], 0.0], atol=1e-9)
    back = tmp_path / "kitti"
    convert_to_kitti(out, back)
    got = read_labels(back / "training" / "label_2" / "000000.txt")
    assert [o.type for o in got] == ["Car", "Van", "Car"]
    for (t, loc, hwl, ry), o in zip(boxes, got):
        assert np.allclose(o.location, np.array(loc) - C2, atol=2e-6)  # the written camera's origin is P2's centre
        assert np.allclose(o.dims, hwl) and math.cos(o.rotation_y - ry) == pytest.approx(1.0, abs=1e-10)
        assert o.alpha == pytest.approx(math.remainder(ry - math.atan2(*(np.array(loc) - C2)[[0, 2]]), 2 * math.pi), abs=2e-6)
    P2 = read_calib(back / "training" / "calib" / "000000.txt")["P2"]
    assert np.allclose(P2[:, :3], KITTI_P2[:, :3], atol=1e-9) and np.allclose(P2[:, 3], 0)
    assert np.allclose(read_denorm(back / "training" / "denorm" / "000000.txt"), [0, -1, 0, 1.65 - C2[1]], atol=1e-9)


def test_kitti_with_a_fixed_camera_height(kitti, tmp_path):
    root, _ = kitti
    report = convert_to_svld3d(root, tmp_path / "svld", source="kitti", camera_height=1.60)
    C2 = -np.linalg.solve(KITTI_P2[:, :3], KITTI_P2[:, 3])
    assert report.heights == [pytest.approx(1.60 - C2[1], abs=1e-12)]
    assert report.max_off_plane_m == pytest.approx(0.05, abs=1e-9)


def test_the_real_svld3d_frame_goes_to_kitti_and_back(svld3d_dir, tmp_path):
    kitti_dir, back = tmp_path / "k", tmp_path / "s"
    convert_to_kitti(svld3d_dir, kitti_dir)
    report = convert_to_svld3d(kitti_dir, back, source="rope3d")
    src_layout, layout = DatasetLayout(svld3d_dir), DatasetLayout(back)
    (iid,) = src_layout.annotation_ids()
    a, b = read_annotation(src_layout.annotation(iid)), read_annotation(layout.annotation(iid))
    cam_a = read_calibration(src_layout.resolve_calibration(a), a.size[:2])
    cam_b = read_calibration(layout.resolve_calibration(b), b.size[:2])
    assert cam_b.height == pytest.approx(cam_a.height, abs=1e-6) and cam_b.focal == pytest.approx(cam_a.focal)
    assert len(a.objects) == len(b.objects) == sum(report.objects.values())
    for oa, ob in zip(a.objects, b.objects):
        assert ob.type == oa.type and np.allclose(ob.dims, oa.dims, atol=1e-9)
        assert _same_points(cam_b.project(ob.vertex3d), cam_a.project(oa.vertex3d), 1e-4)
        uv = cam_a.project(oa.vertex3d)  # the real label's bbox2d is whole pixels of its LabelImg-3D vertices
        assert np.allclose(ob.bbox2d, np.concatenate([uv.min(0), np.ptp(uv, 0)]), atol=0.01)
    assert check_dataset(back, tolerance_px=1e-3, tolerance_m=1e-4).ok


# --------------------------------------------------------------------------- errors
def test_errors_name_the_file_line_and_field(rope3d, tmp_path):
    src = tmp_path / "src"
    d = src / "training"
    for sub in ("label_2", "calib"):
        (d / sub).mkdir(parents=True)
    cam = ROPE_CAMS["rope_a"]
    (d / "label_2" / "f1.txt").write_text(label_text(cam, ROPE_BOXES[:1]))
    (d / "calib" / "f1.txt").write_text(_p2_line(p2_of(cam)) + "\n")
    with pytest.raises(DataFormatError, match=r"f1.txt: field 'denorm'"):
        convert_to_svld3d(src, tmp_path / "o1", source="rope3d", image_size=SIZE)
    with pytest.raises(DataFormatError, match=r"f1.txt: field 'image'.*--image-size"):
        convert_to_svld3d(src, tmp_path / "o2", source="kitti")
    report = convert_to_svld3d(src, tmp_path / "o3", source="kitti", image_size=SIZE)  # labels without images
    assert report.frames == 1 and not (tmp_path / "o3" / "JPEGImages").exists()
    (d / "label_2" / "f1.txt").write_text("Car 0 0 0 1 2 3 4 1.5 -1.8 4 0 1.6 10 0\n")
    with pytest.raises(DataFormatError, match=r"f1.txt: field 'line 1 h w l'"):
        convert_to_svld3d(src, tmp_path / "o4", source="kitti", image_size=SIZE)
    (d / "label_2" / "f2.txt").write_text("")
    with pytest.raises(DataFormatError, match=r"f2.txt: field 'calib'"):
        convert_to_svld3d(src, tmp_path / "o5", source="kitti", image_size=SIZE)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="label_2"):
        convert_to_svld3d(tmp_path / "empty", tmp_path / "o6", source="kitti")
    with pytest.raises(ValueError, match="into its source"):
        convert_to_svld3d(src, src / "out", source="kitti")
    with pytest.raises(ValueError, match="camera height must be a finite number > 0"):
        convert_to_svld3d(src, tmp_path / "o7", source="kitti", camera_height=-1.0)
    assert not (tmp_path / "o7").exists()


def test_a_label_linked_from_outside_the_source_is_refused(tmp_path):
    src = tmp_path / "src" / "training"
    (src / "label_2").mkdir(parents=True)
    (src / "calib").mkdir()
    outside = tmp_path / "elsewhere.txt"
    outside.write_text("")
    os.symlink(outside, src / "label_2" / "x.txt")
    (src / "calib" / "x.txt").write_text(_p2_line(p2_of(ROPE_CAMS["rope_a"])) + "\n")
    with pytest.raises(DataFormatError, match="outside the source root"):
        convert_to_svld3d(tmp_path / "src", tmp_path / "o", source="kitti", image_size=SIZE)
