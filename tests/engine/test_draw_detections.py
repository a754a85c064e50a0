"""What the annotated pictures of ``predict`` draw: the 3D box projected through the frame's camera (default), the
vertex head's points, or both (``--draw``)."""
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.decode import Detections
from centerloc3d.engine.predict import draw_detections
from centerloc3d.geometry import CameraModel, box_vertices

EXE = Path(sys.executable).with_name("centerloc3d")


def _camera():
    return CameraModel(focal=1000.0, tilt=0.2, pan=0.1, height=8.0, image_size=(640, 360))


def _detection(camera, shift=(60.0, -40.0)):
    """One car 30 m along the road whose vertex head's points stand ``shift`` px off its projected 3D box."""
    center, dims = np.array([[1.0, 30.0, 0.75]]), np.array([[4.5, 1.8, 1.5]])
    projected = camera.project(box_vertices(center[0], dims[0])).reshape(1, 8, 2)
    return Detections(cls=np.array([0]), score=np.array([0.9]), centroid2d=camera.project(center),
                      vertex2d=projected + np.asarray(shift), dims=dims, center3d=center,
                      box3d=np.concatenate([center, dims, [[0.0]]], 1)), projected


def _painted(picture, blank):
    return np.any(picture != blank, axis=2)


def _share_on(mask, points):
    """The share of the pixels on the 12 edges between ``points (8, 2)`` that ``mask`` paints."""
    from centerloc3d.viz import BOX_EDGES

    hits = total = 0
    for a, b in BOX_EDGES:
        for t in np.linspace(0.1, 0.9, 9):
            u, v = np.rint(points[a] + t * (points[b] - points[a])).astype(int)
            if 0 <= v < mask.shape[0] and 0 <= u < mask.shape[1]:
                total += 1
                hits += bool(mask[v, u])
    return hits / total


def test_the_projected_box_is_drawn_by_default_and_the_vertices_on_request():
    camera = _camera()
    det, projected = _detection(camera)
    np.testing.assert_allclose(det.projected_vertices(camera.P), projected, atol=1e-9)
    blank = np.full((360, 640, 3), 128, np.uint8)
    box = _painted(draw_detections(blank, det, camera.P), blank)
    vertices = _painted(draw_detections(blank, det, camera.P, draw="vertices"), blank)
    both = _painted(draw_detections(blank, det, camera.P, draw="both"), blank)
    assert _share_on(box, projected[0]) == 1.0 and _share_on(box, det.vertex2d[0]) < 0.5
    assert _share_on(vertices, det.vertex2d[0]) == 1.0 and _share_on(vertices, projected[0]) < 0.5
    assert _share_on(both, projected[0]) == 1.0 and _share_on(both, det.vertex2d[0]) == 1.0
    assert np.array_equal(draw_detections(blank, det, None, draw="vertices"), draw_detections(blank, det, camera.P,
                                                                                            draw="vertices"))


def test_bad_draw_settings_are_refused():
    camera = _camera()
    det, _ = _detection(camera)
    blank = np.zeros((360, 640, 3), np.uint8)
    with pytest.raises(ValueError, match="draw must be one of box, vertices, both"):
        draw_detections(blank, det, camera.P, draw="boxes")
    with pytest.raises(ValueError, match="needs the frame's camera matrix P"):
        draw_detections(blank, det)


def test_predict_draws_what_draw_asks_and_writes_the_same_detections(one_step_checkpoint, tmp_path):
    scene, root, ckpt = one_step_checkpoint("drawscene")
    image = sorted((root / "JPEGImages").glob("*.jpg"))[0]
    outs = {}
    for draw in ("box", "vertices"):
        out = tmp_path / draw
        args = [str(EXE), "predict", "--checkpoint", str(ckpt), "--scene", str(scene), str(image), "--out", str(out),
                "--score-threshold", "0", "--K", "3"] + ([] if draw == "box" else ["--draw", draw])
        done = subprocess.run(args, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        outs[draw] = out
    assert (outs["box"] / "detections.jsonl").read_text() == (outs["vertices"] / "detections.jsonl").read_text()
    pictures = [cv2.imread(str(outs[d] / "vis" / f"{image.stem}.jpg")) for d in ("box", "vertices")]
    assert pictures[0].shape == pictures[1].shape and np.abs(pictures[0].astype(int) - pictures[1]).max() > 100
    done = subprocess.run([str(EXE), "predict", "--checkpoint", str(ckpt), "--scene", str(scene), str(image), "--out",
                           str(tmp_path / "bad"), "--draw", "wire"], capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and "--draw" in done.stderr and "box" in done.stderr
