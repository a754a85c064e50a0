"""The annotation page in a real headless browser: click, adjust, save, and the XML against the analytic box."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

try:
    from playwright.sync_api import expect
except ImportError:  # the browser fixture skips (fails under CI) with the reason
    expect = None

from centerloc3d.geometry import box_2d, box_from_base_point, box_vertices, perspective_from_center
from centerloc3d.io.svld3d import read_annotation, read_calibration

PRIOR_CAR = (4.39, 1.79, 1.47)  # vehicle_meshes/types.py, the means (docs/architecture.md, "Reference scenes")


def frame_ids(root: Path) -> list[str]:
    return sorted(p.stem for p in (root / "JPEGImages").glob("*.jpg"))


def camera_of(root: Path):
    (calib,) = sorted((root / "Calib").glob("*.xml"))
    return read_calibration(calib, (480, 270))


def open_page(page, base: str, frame_id: str):
    page.goto(base + "/")
    page.wait_for_selector(f'body[data-ready="{frame_id}"]', timeout=30000)


def page_point(page, u: float, v: float) -> tuple[int, int, float, float]:
    """Whole page coordinates near image pixel (u, v) and the exact image pixel they are (pixel centres at integers)."""
    box = page.locator("#canvas").bounding_box()
    sx, sy = box["width"] / 480, box["height"] / 270
    x, y = round(box["x"] + (u + 0.5) * sx), round(box["y"] + (v + 0.5) * sy)
    return x, y, (x - box["x"]) / sx - 0.5, (y - box["y"]) / sy - 0.5


def press(page, key: str, times: int = 1):
    for _ in range(times):
        page.keyboard.press(key)


def assert_local_only(page, base: str):
    assert page.requests_seen and all(url.startswith(base + "/") for url in page.requests_seen), page.requests_seen
    assert page.errors_seen == []


def test_click_adjust_save_gives_the_analytic_box(page, serve, root_copy):
    ids = frame_ids(root_copy)
    original = {i: read_annotation(root_copy / "Annotations" / f"{i}.xml") for i in ids}
    (root_copy / "Annotations" / f"{ids[0]}.xml").unlink()
    camera = camera_of(root_copy)
    base = serve(root_copy)
    open_page(page, base, ids[0])
    assert "new" in page.text_content("#frame-state")
    assert page.locator("#canvas").evaluate("c => [c.width, c.height]") == [480, 270]

    x, y, u, v = page_point(page, 250.0, 205.0)
    page.mouse.click(x, y)
    ground = camera.backproject([[u, v]])[0]
    assert page.text_content("#box-count") == "(1 box)"
    assert float(page.input_value("#f-l")) == pytest.approx(PRIOR_CAR[0])
    assert float(page.input_value("#f-x")) == pytest.approx(ground[0], abs=1e-3)

    press(page, "q", 5)            # l + 0.5 m
    press(page, "Shift+W", 3)      # w + 0.03 m
    press(page, "r", 10)           # yaw + 10 degrees
    press(page, "ArrowLeft", 2)    # x - 0.2 m
    press(page, "ArrowUp")         # y + 0.1 m
    dims = np.array([PRIOR_CAR[0] + 0.5, PRIOR_CAR[1] + 0.03, PRIOR_CAR[2]])
    yaw = math.radians(10.0)
    v1 = np.array([ground[0] - 0.2, ground[1] + 0.1, 0.0])
    persp = "right" if ground[0] >= 0 else "left"
    assert float(page.input_value("#f-l")) == pytest.approx(dims[0])
    assert float(page.input_value("#f-yaw")) == pytest.approx(10.0)

    # drag the box by its middle: the base point moves with the road point under the mouse
    verts = box_from_base_point(camera, camera.project(v1[None])[0], dims, persp, yaw)
    mid = camera.project(verts.mean(0)[None])[0]
    x0, y0, u0, v0 = page_point(page, mid[0], mid[1])
    x1, y1, u1, v1_ = page_point(page, mid[0] + 18, mid[1] + 9)
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move(x1, y1, steps=5)
    page.mouse.up()
    g0, g1 = camera.backproject([[u0, v0], [u1, v1_]])
    v1 = v1 + (g1 - g0)

    press(page, "e")               # h + 0.1 m, then undone
    assert float(page.input_value("#f-h")) == pytest.approx(PRIOR_CAR[2] + 0.1)
    press(page, "z")
    assert float(page.input_value("#f-h")) == pytest.approx(PRIOR_CAR[2])

    press(page, "Control+s")
    expect(page.locator("#status")).to_have_text(re.compile(r"^saved "))

    ann = read_annotation(root_copy / "Annotations" / f"{ids[0]}.xml")
    assert not (root_copy / "Annotations" / f"{ids[0]}.xml.bak").exists()  # nothing to back up: a new file
    (obj,) = ann.objects
    expected = box_from_base_point(camera, camera.project(v1[None])[0], dims, persp, yaw)
    v2 = camera.project(expected)
    assert obj.type == "Car" and obj.perspective == persp
    np.testing.assert_allclose(obj.dims, dims, atol=1e-9)
    np.testing.assert_allclose(obj.vertex3d, expected, atol=1e-6)
    np.testing.assert_allclose(obj.vertex2d, v2, atol=1e-6)
    np.testing.assert_allclose(obj.base_point, v2[1], atol=1e-6)
    np.testing.assert_allclose(obj.centroid2d, camera.project(expected.mean(0)[None])[0], atol=1e-6)
    np.testing.assert_allclose(obj.bbox2d, box_2d(v2, (480, 270)), atol=1e-6)
    assert obj.angle == pytest.approx(190.0)
    assert ann.size == (480, 270, 3) and ann.filename == f"JPEGImages/{ids[0]}.jpg"

    # the progress view: every frame has a file again, one more car than the generator wrote
    cars = sum(o.type == "Car" for i in ids[1:] for o in original[i].objects) + 1
    assert page.text_content("#progress") == f"{len(ids)} of {len(ids)} frames done"
    assert page.text_content('#per-type tr[data-type="Car"] td:nth-child(2)') == str(cars)
    assert_local_only(page, base)


def test_saved_labels_reopen_delete_copy_previous_and_backup(page, serve, root_copy):
    ids = frame_ids(root_copy)
    first = root_copy / "Annotations" / f"{ids[0]}.xml"
    before, before_bytes = read_annotation(first), first.read_bytes()
    n = len(before.objects)
    assert n >= 2
    (root_copy / "Annotations" / f"{ids[1]}.xml").unlink()
    camera = camera_of(root_copy)
    base = serve(root_copy)
    open_page(page, base, ids[0])
    assert page.text_content("#box-count") == f"({n} boxes)"

    press(page, "Control+s")  # unchanged boxes: the same 3D boxes, exact 2D values, the old file kept as .bak
    expect(page.locator("#status")).to_have_text(re.compile(r"^saved "))
    assert (first.with_name(first.name + ".bak")).read_bytes() == before_bytes
    resaved = read_annotation(first)
    for old, new in zip(before.objects, resaved.objects, strict=True):
        assert (old.type, old.perspective) == (new.type, new.perspective)
        np.testing.assert_allclose(new.vertex3d, old.vertex3d, atol=1e-6)
        np.testing.assert_allclose(new.vertex2d, camera.project(old.vertex3d), atol=1e-6)
        np.testing.assert_allclose(new.vertex2d, old.vertex2d, atol=1e-4)  # the generator keeps 4 decimals
        assert new.extra == old.extra

    press(page, "Tab")            # the first box is selected on opening: Tab selects the second
    press(page, "Delete")
    assert page.text_content("#box-count") == f"({n - 1} boxes)"
    page.click("#save")
    expect(page.locator("#status")).to_contain_text("previous version kept")
    kept = read_annotation(first)
    assert len(kept.objects) == n - 1
    np.testing.assert_allclose(np.stack([o.vertex3d for o in kept.objects]),
                               np.stack([o.vertex3d for k, o in enumerate(before.objects) if k != 1]), atol=1e-6)
    assert len(read_annotation(first.with_name(first.name + ".bak")).objects) == n  # the version before

    press(page, "n")
    page.wait_for_selector(f'body[data-ready="{ids[1]}"]')
    assert page.text_content("#box-count") == "(0 boxes)"
    press(page, "c")
    expect(page.locator("#box-count")).to_have_text(f"({n - 1} boxes)")
    press(page, "Control+s")
    expect(page.locator("#status")).to_have_text(re.compile(r"^saved "))
    copied = read_annotation(root_copy / "Annotations" / f"{ids[1]}.xml")
    np.testing.assert_allclose(np.stack([o.vertex3d for o in copied.objects]),
                               np.stack([o.vertex3d for o in kept.objects]), atol=1e-6)
    assert all("visibility" not in o.extra for o in copied.objects)  # the previous frame's pixels say nothing here

    press(page, "b")
    page.wait_for_selector(f'body[data-ready="{ids[0]}"]')
    assert page.text_content("#box-count") == f"({n - 1} boxes)"
    assert_local_only(page, base)


def test_pre_annotation_from_a_checkpoint(page, serve, root_copy, annotate_data):
    import cv2

    from centerloc3d.engine.inference import Predictor

    ckpt = annotate_data[1]
    ids = frame_ids(root_copy)
    (root_copy / "Annotations" / f"{ids[0]}.xml").unlink()
    camera = camera_of(root_copy)
    base = serve(root_copy, checkpoint=ckpt, score_threshold=0.0, K=3)
    open_page(page, base, ids[0])
    assert page.text_content("#frame-state") == "unsaved (predicted)"
    assert page.text_content("#box-count") == "(3 boxes)"
    assert page.is_visible("#preannotate")
    press(page, "Control+s")
    expect(page.locator("#status")).to_have_text(re.compile(r"^saved "))

    rgb = cv2.imread(str(root_copy / "JPEGImages" / f"{ids[0]}.jpg"))[..., ::-1].copy()
    det = Predictor.from_checkpoint(ckpt, score_threshold=0.0, K=3)([rgb], [camera.P])[0]
    expected = box_vertices(det.center3d, det.dims, 0.0, perspective_from_center(det.center3d))
    ann = read_annotation(root_copy / "Annotations" / f"{ids[0]}.xml")
    assert [o.type for o in ann.objects] == det.names
    np.testing.assert_allclose(np.stack([o.vertex3d for o in ann.objects]), expected, atol=1e-6)
    np.testing.assert_allclose([float(o.extra["score"]) for o in ann.objects], det.score, rtol=1e-5)

    # a saved frame opens as saved; the button replaces its boxes by the detections again
    page.reload()
    page.wait_for_selector(f'body[data-ready="{ids[0]}"]')
    assert page.text_content("#frame-state") == "saved"
    page.click("#preannotate")
    expect(page.locator("#status")).to_contain_text("detection(s)")
    assert page.text_content("#frame-state") == "unsaved (predicted)"
    assert_local_only(page, base)


def test_a_bad_folder_gets_a_clear_page(page, serve, tmp_path):
    bad = tmp_path / "photos"
    bad.mkdir()
    (bad / "notes.txt").write_text("not a dataset")
    base = serve(bad)
    page.goto(base + "/")
    text = page.text_content("body")
    assert "Cannot open this folder" in text and "not an SVLD-3D folder" in text and "JPEGImages/" in text
    assert "Traceback" not in page.content()


def test_a_malformed_label_file_is_shown_and_the_others_open(page, serve, root_copy):
    ids = frame_ids(root_copy)
    (root_copy / "Annotations" / f"{ids[0]}.xml").write_text("<annotation><filename>x.jpg")
    base = serve(root_copy)
    open_page(page, base, ids[0])
    error = page.text_content("#error")
    assert page.is_visible("#error") and f"{ids[0]}.xml" in error and "malformed XML" in error
    assert "Traceback" not in error
    press(page, "n")
    page.wait_for_selector(f'body[data-ready="{ids[1]}"]')
    assert not page.is_visible("#error")
    assert page.text_content("#box-count") != "(0 boxes)"


def test_the_horizon_is_drawn_where_the_camera_puts_it(page, serve, root_copy):
    from centerloc3d.geometry import CameraModel
    from centerloc3d.io.svld3d import write_calibration

    ids = frame_ids(root_copy)
    (calib,) = sorted((root_copy / "Calib").glob("*.xml"))
    camera = CameraModel(focal=720.0, tilt=0.12, pan=0.2, height=9.0, image_size=(480, 270))  # horizon at v ~ 48
    write_calibration(camera, calib)
    for xml in (root_copy / "Annotations").glob("*.xml"):
        xml.unlink()
    base = serve(root_copy)
    open_page(page, base, ids[0])
    a, b, c = camera.horizon()
    us = np.arange(20, 460, 3)
    vs = -(a * us + c) / b
    pixels = page.locator("#canvas").evaluate(
        "(c, pts) => pts.map(([u, v]) => Array.from(c.getContext('2d').getImageData(u, v, 1, 1).data))",
        [[int(u), int(round(v))] for u, v in zip(us, vs)])
    yellow = [r > 200 and g > 150 and bl < 110 for r, g, bl, _ in pixels]  # the dashed line, #facc15
    assert np.mean(yellow) > 0.4
    off = page.locator("#canvas").evaluate(  # 12 px below it: not the line
        "(c, pts) => pts.map(([u, v]) => Array.from(c.getContext('2d').getImageData(u, v, 1, 1).data))",
        [[int(u), int(round(v)) + 12] for u, v in zip(us, vs)])
    assert np.mean([r > 200 and g > 150 and bl < 110 for r, g, bl, _ in off]) < 0.1


def test_type_fields_wheel_and_side(page, serve, root_copy):
    ids = frame_ids(root_copy)
    (root_copy / "Annotations" / f"{ids[0]}.xml").unlink()
    camera = camera_of(root_copy)
    base = serve(root_copy)
    open_page(page, base, ids[0])
    x, y, u, v = page_point(page, 150.0, 220.0)
    page.mouse.click(x, y)
    press(page, "2")                                   # Truck: its mean size
    assert page.input_value("#f-type") == "Truck"
    assert float(page.input_value("#f-w")) == pytest.approx(2.28)
    page.fill("#f-l", "9.5")
    page.press("#f-l", "Tab")                          # a field's change is one edit
    page.focus("#canvas")
    page.mouse.move(x + 5, y - 5)
    page.mouse.wheel(0, -100)                          # + 1 degree
    assert float(page.input_value("#f-yaw")) == pytest.approx(1.0)
    ground = camera.backproject([[u, v]])[0]
    side = "right" if ground[0] >= 0 else "left"
    other = "left" if side == "right" else "right"
    press(page, "v")                                   # the same box seen on its other side
    assert page.input_value("#f-perspective") == other
    press(page, "Control+s")
    expect(page.locator("#status")).to_have_text(re.compile(r"^saved "))

    dims, yaw = np.array([9.5, 2.28, 2.38]), math.radians(1.0)
    placed = box_from_base_point(camera, [u, v], dims, side, yaw)
    (obj,) = read_annotation(root_copy / "Annotations" / f"{ids[0]}.xml").objects
    assert (obj.type, obj.perspective) == ("Truck", other)
    np.testing.assert_allclose(obj.vertex3d, box_vertices(placed.mean(0), dims, yaw, other), atol=1e-6)
    np.testing.assert_allclose(obj.vertex3d[1], placed[0], atol=1e-6)   # vertex 0 became the base point
    np.testing.assert_allclose(obj.vertex2d, camera.project(obj.vertex3d), atol=1e-6)
