"""``centerloc3d calib`` through the real console script."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.geometry import CameraModel
from centerloc3d.io.svld3d import read_calibration

EXE = Path(sys.executable).with_name("centerloc3d")


def run(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


def test_vwl_then_refine_then_show(tmp_path):
    true = CameraModel(2878.13, 0.17874, 0.0, 10.11908, (1920, 1080))  # pan exactly 0
    X = lambda x, y: true.project([[x, y, 0.0]])[0]
    lane1 = [*X(1.0, 40), *X(1.0, 90)]
    lane2 = [*X(4.5, 40), *X(4.5, 90)]
    pts = [*X(2.0, 50), *X(2.0, 62)]
    out = tmp_path / "vwl.xml"
    r = run("calib", "vwl", "--lane1", *lane1, "--lane2", *lane2, "--lane-width", 3.5, "--length-points", *pts,
            "--length", 12, "--image-size", 1920, 1080, "--out", out)
    assert r.returncode == 0, r.stderr
    cam = read_calibration(out, (1920, 1080))
    assert cam.focal == pytest.approx(true.focal, rel=1e-9) and abs(cam.pan) < 1e-12
    marks = tmp_path / "marks.csv"
    rows = ["u1,v1,u2,v2,metres"]
    for y in (30, 50, 70, 90):
        a, b = X(3.0, y), X(3.0, y + 6)
        rows.append(",".join(map(str, [*a, *b, 6.0])))
    marks.write_text("\n".join(rows) + "\n")
    refined = tmp_path / "refined.xml"
    r = run("calib", "refine", "--calib", out, "--image-size", 1920, 1080, "--marks", marks, "--out", refined)
    assert r.returncode == 0, r.stderr
    assert "refined 0.00 %" in r.stdout
    r = run("calib", "show", refined)
    assert r.returncode == 0 and "focal      2878.130 px" in r.stdout


def test_errors_are_one_line_without_traceback(tmp_path):
    r = run("calib", "show", tmp_path / "missing.xml")
    assert r.returncode == 2 and "missing.xml" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.xml"
    bad.write_text("<opencv_storage><f>abc</f></opencv_storage>")
    r = run("calib", "show", bad)
    assert r.returncode == 2 and "bad.xml" in r.stderr and "'f'" in r.stderr and "Traceback" not in r.stderr
