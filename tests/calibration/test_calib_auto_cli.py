"""``centerloc3d calib auto`` through the console script, on the synthetic road of a known camera."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.calibration import mark_errors
from centerloc3d.io.svld3d import read_calibration

EXE = Path(sys.executable).with_name("centerloc3d")


def run(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.fixture
def files(road_image, tmp_path):
    image, mask, camera = road_image
    cv2.imwrite(str(tmp_path / "frame.png"), image)
    cv2.imwrite(str(tmp_path / "mask.png"), mask.astype(np.uint8) * 255)
    return tmp_path, camera


def test_auto_writes_the_calibration_and_the_picture(files):
    tmp, true = files
    r = run("calib", "auto", "--image", tmp / "frame.png", "--mask", tmp / "mask.png", "--out", tmp / "calib.xml")
    assert r.returncode == 0, r.stderr
    assert "confidence" in r.stdout and "road vanishing point" in r.stdout
    # no --dash: both road standards are tried and the chosen one is named
    assert "road standard road" in r.stdout and "road standard motorway" in r.stdout
    assert "dashes 3 + 6 m" in r.stdout.split("<- chosen")[0].splitlines()[-1]
    cam = read_calibration(tmp / "calib.xml", true.image_size)
    assert cam.focal == pytest.approx(true.focal, rel=0.03) and cam.height == pytest.approx(true.height, rel=0.03)
    picture = cv2.imread(str(tmp / "calib_found.png"))
    assert picture is not None and picture.shape[0] > 100


def test_auto_with_a_stated_dash_pattern_uses_it(files):
    tmp, true = files
    r = run("calib", "auto", "--image", tmp / "frame.png", "--mask", tmp / "mask.png", "--lane-width", "3.5",
            "--dash", "3", "6", "--out", tmp / "stated.xml")
    assert r.returncode == 0, r.stderr
    assert "road standard" not in r.stdout and "priors: lane width 3.5 m, dashes 3 m + gaps 6 m" in r.stdout
    cam = read_calibration(tmp / "stated.xml", true.image_size)
    assert cam.focal == pytest.approx(true.focal, rel=0.03) and cam.height == pytest.approx(true.height, rel=0.03)


def test_auto_with_marks_refines(files):
    tmp, true = files
    # exact marks of the true camera: 10 m along the road and a 7 m width, at several places
    rows = ["u1,v1,u2,v2,metres"]
    for x, y in ((-3.0, 15.0), (0.5, 30.0), (4.0, 50.0)):
        a, b = true.project([[x, y, 0.0], [x, y + 10.0, 0.0]])
        rows.append(",".join(map(str, [*a, *b, 10.0])))
        a, b = true.project([[x - 3.5, y, 0.0], [x + 3.5, y, 0.0]])
        rows.append(",".join(map(str, [*a, *b, 7.0])))
    (tmp / "marks.csv").write_text("\n".join(rows) + "\n")
    r = run("calib", "auto", "--image", tmp / "frame.png", "--mask", tmp / "mask.png", "--marks", tmp / "marks.csv",
            "--out", tmp / "refined.xml", "--picture", tmp / "found.png")
    assert r.returncode == 0, r.stderr
    cam = read_calibration(tmp / "refined.xml", true.image_size)
    marks = [((float(v[0]), float(v[1])), (float(v[2]), float(v[3])), float(v[4]))
             for v in (row.split(",") for row in rows[1:])]
    assert np.max(np.abs(mark_errors(cam, marks))) < 0.005
    assert (tmp / "found.png").is_file()


def test_auto_errors_name_the_file(files):
    tmp, _ = files
    r = run("calib", "auto", "--image", tmp / "missing.png", "--out", tmp / "c.xml")
    assert r.returncode == 2 and "missing.png" in r.stderr and "Traceback" not in r.stderr
    cv2.imwrite(str(tmp / "small.png"), np.zeros((10, 10), np.uint8))
    r = run("calib", "auto", "--image", tmp / "frame.png", "--mask", tmp / "small.png", "--out", tmp / "c.xml")
    assert r.returncode == 2 and "small.png" in r.stderr and "Traceback" not in r.stderr
    blank = np.full((720, 1280, 3), 100, np.uint8)
    cv2.imwrite(str(tmp / "blank.png"), blank)
    r = run("calib", "auto", "--image", tmp / "blank.png", "--out", tmp / "c.xml")
    assert r.returncode == 2 and "marking segment" in r.stderr and not (tmp / "c.xml").exists()
