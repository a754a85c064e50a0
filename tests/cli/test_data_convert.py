"""``centerloc3d data convert`` end to end on a one-frame Rope3D folder written here, and its errors."""
import csv
import math

import numpy as np
import pytest

from centerloc3d.cli import main
from centerloc3d.geometry import CameraModel
from centerloc3d.io.kitti import KittiObject, write_calib, write_denorm, write_labels
from centerloc3d.io.svld3d import read_annotation

SIZE = (640, 360)
CAM = CameraModel(500.0, 0.3, 0.0, 6.0, SIZE)


def _rope3d(root, bbox=(300.0, 150.0, 340.0, 190.0)):
    """One frame: a Car 20 m down the road, heading away (ry = -pi/2), with the 2D box ``bbox``; one Pedestrian."""
    d = root / "training"
    R, C = CAM.R, CAM.center
    loc = R @ (np.array([0.0, 20.0, 0.0]) - C)
    car = KittiObject("Car", 0.0, 0, -math.pi / 2, np.array(bbox), np.array([1.5, 1.8, 4.5]), loc, -math.pi / 2)
    ped = KittiObject("Pedestrian", 0.0, 0, 0.0, np.array(bbox), np.array([1.7, 0.6, 0.6]), loc + [2, 0, 0], 0.0)
    write_labels(d / "label_2" / "000001.txt", [car, ped])
    write_calib(d / "calib" / "000001.txt", np.hstack([CAM.K, np.zeros((3, 1))]))
    write_denorm(d / "denorm" / "000001.txt", [*R[:, 2], CAM.height])
    return root


def _projected_box():
    x, y, l, w, h = 0.0, 20.0, 4.5, 1.8, 1.5
    pts = np.array([[x + a * w / 2, y + b * l / 2, z] for a in (-1, 1) for b in (-1, 1) for z in (0, h)])
    uv = CAM.project(pts)
    return np.concatenate([uv.min(0), uv.max(0)])


def test_convert_rope3d_to_svld3d_and_back_through_the_cli(tmp_path, capsys):
    box = _projected_box() + [0.0, 0.0, 0.0, 2.5]  # the labelled box reaches 2.5 px lower than the 3D box
    src = _rope3d(tmp_path / "rope", tuple(box))
    out = tmp_path / "svld"
    assert main(["data", "convert", "--from", "rope3d", "--to", "svld3d", str(src), str(out), "--image-size", "640",
                 "360", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "converted 1 frames, 1 vehicles (Car 1)" in text and "skipped: 1 objects of other types (Pedestrian 1)" in text
    assert "median 2.50, max 2.50 (000001 line 1)" in text
    (row,) = list(csv.DictReader((out / "convert_box2d.csv").open()))
    assert float(row["d_bottom"]) == pytest.approx(2.5, abs=0.01) and float(row["d_left"]) < 0.01
    obj = read_annotation(out / "Annotations" / "000001.xml").objects[0]
    assert np.allclose(obj.vertex3d[:4].mean(0), [0.0, 20.0, 0.0], atol=1e-5)
    assert main(["data", "check", str(out), "--no-images", "--tolerance-px", "0.001"]) == 1  # only the missing image
    assert "image 000001.jpg is missing" in capsys.readouterr().out
    back = tmp_path / "kitti"
    assert main(["data", "convert", "--from", "svld3d", "--to", "kitti", str(out), str(back), "--no-progress"]) == 0
    assert "converted 1 images, 1 vehicles (Car 1)" in capsys.readouterr().out
    fields = (back / "training" / "label_2" / "000001.txt").read_text().split()
    assert fields[0] == "Car" and float(fields[14]) == pytest.approx(-math.pi / 2, abs=1e-6)


def test_cli_errors(tmp_path, capsys):
    assert main(["data", "convert", "--from", "kitti", "--to", "kitti", str(tmp_path), str(tmp_path / "o")]) == 2
    assert "not a conversion" in capsys.readouterr().err
    src = _rope3d(tmp_path / "rope")
    (src / "training" / "label_2" / "000001.txt").write_text("Car 0 0 0 1 2 3 4 1 1 1 0 0\n")
    assert main(["data", "convert", "--from", "rope3d", "--to", "svld3d", str(src), str(tmp_path / "o"),
                 "--image-size", "640", "360", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "000001.txt: field 'line 1': expected 15 fields" in err
    assert main(["data", "convert", "--from", "rope3d", "--to", "svld3d", str(src), str(tmp_path / "o"),
                 "--camera-height", "1.65", "--no-progress"]) == 1
    assert "--camera-height is for --from kitti" in capsys.readouterr().err
