"""The annotation server without a browser: safety, errors, LabelImg-3D files, saving rules."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.annotate import create_app
from centerloc3d.annotate.server import STATIC
from centerloc3d.annotate.store import box_world_vertices, label_from_box
from centerloc3d.io.svld3d import read_annotation, read_calibration, with_objects, write_annotation


def frame_ids(root: Path) -> list[str]:
    return sorted(p.stem for p in (root / "JPEGImages").glob("*.jpg"))


@pytest.fixture
def client(root_copy):
    return create_app(root_copy).test_client()


def test_paths_outside_the_root_are_refused(root_copy, tmp_path):
    ids = frame_ids(root_copy)
    outside = tmp_path / "secret.jpg"
    shutil.copy(root_copy / "JPEGImages" / f"{ids[0]}.jpg", outside)
    (root_copy / "JPEGImages" / f"{ids[0]}.jpg").unlink()
    (root_copy / "JPEGImages" / f"{ids[0]}.jpg").symlink_to(outside)
    client = create_app(root_copy).test_client()
    r = client.get(f"/api/frames/{ids[0]}/image")
    assert r.status_code == 403 and "outside the annotated folder" in r.get_json()["error"]
    for path in ("/api/frames/..%2F..%2Fetc%2Fpasswd/image", "/api/frames/../../etc/passwd", "/api/frames/nope"):
        r = client.get(path)
        assert r.status_code == 404, path
    assert "no frame 'nope'" in client.get("/api/frames/nope").get_json()["error"]
    assert client.get("/static/../store.py").status_code == 404
    assert client.get(f"/api/frames/{ids[1]}/image").status_code == 200

    # a recorded calibration path climbing out of the root
    ann = read_annotation(root_copy / "Annotations" / f"{ids[1]}.xml")
    ann.calibfile = "../../elsewhere/calib.xml"
    write_annotation(ann, root_copy / "Annotations" / f"{ids[1]}.xml")
    r = client.get(f"/api/frames/{ids[1]}")
    assert r.status_code == 400 and "points outside the dataset root" in r.get_json()["error"]


def test_requests_from_other_hosts_and_sites_are_refused(client, root_copy):
    ids = frame_ids(root_copy)
    assert client.get("/", headers={"Host": "attacker.example:8000"}).status_code == 403  # DNS rebinding
    assert client.get("/", headers={"Host": "localhost:8000"}).status_code == 200
    save = f"/api/frames/{ids[0]}/save"
    before = (root_copy / "Annotations" / f"{ids[0]}.xml").read_bytes()
    r = client.post(save, json={"boxes": []}, headers={"Origin": "http://attacker.example"})
    assert r.status_code == 403 and "another site" in r.get_json()["error"]
    r = client.post(save, data="boxes=", content_type="application/x-www-form-urlencoded")
    assert r.status_code == 415
    assert (root_copy / "Annotations" / f"{ids[0]}.xml").read_bytes() == before
    assert not (root_copy / "Annotations" / f"{ids[0]}.xml.bak").exists()


def test_the_page_loads_only_files_of_the_package(client):
    r = client.get("/")
    assert r.status_code == 200
    csp = r.headers["Content-Security-Policy"]
    assert "default-src 'none'" in csp and "script-src 'self'" in csp and "style-src 'self'" in csp
    page = r.get_data(as_text=True)
    refs = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert sorted(refs) == ["/static/app.js", "/static/style.css"]
    for ref in refs:
        served = client.get(ref)
        assert served.status_code == 200
        assert served.data == (STATIC / Path(ref).name).read_bytes()
    for path in STATIC.iterdir():
        assert not re.search(r"https?://", path.read_text(encoding="utf-8")), f"{path.name} names an outside address"


def test_bad_saves_are_refused_with_a_clear_message(client, root_copy):
    ids = frame_ids(root_copy)
    target = root_copy / "Annotations" / f"{ids[0]}.xml"
    before = target.read_bytes()
    box = {"type": "Car", "x": 1.0, "y": 30.0, "l": 4.0, "w": 1.8, "h": 1.5, "yaw": 0.0, "perspective": "right"}
    for change, message in (({"l": -1.0}, "object 0: l must be > 0 m"), ({"type": "Tank"}, "type must be one of"),
                            ({"y": -30.0}, "behind the camera"), ({"x": "1"}, "x must be a finite number"),
                            ({"perspective": "top"}, "perspective must be")):
        r = client.post(f"/api/frames/{ids[0]}/save", json={"boxes": [{**box, **change}]})
        assert r.status_code == 400 and message in r.get_json()["error"], (change, r.get_json())
    assert target.read_bytes() == before
    assert client.post(f"/api/frames/{ids[0]}/save", json={"boxes": [box]}).status_code == 200
    assert len(read_annotation(target).objects) == 1
    assert target.with_name(target.name + ".bak").read_bytes() == before
    r = client.post(f"/api/frames/{ids[0]}/predict", json={})
    assert r.status_code == 400 and "--checkpoint" in r.get_json()["error"]


def test_a_labelimg3d_file_opens_and_keeps_its_boxes(root_copy):
    """A file as LabelImg-3D writes it: Windows paths of the annotator's machine, whole pixels, veh_angle."""
    ids = frame_ids(root_copy)
    path = root_copy / "Annotations" / f"{ids[0]}.xml"
    ann = read_annotation(path)
    (calib,) = sorted((root_copy / "Calib").glob("*.xml"))
    ann.filename = f"E:/PythonCodes/labelimg3d/dataset_demo/{ids[0]}.jpg"
    ann.calibfile = f"E:\\PythonCodes\\labelimg3d\\dataset_demo\\calib\\{calib.name}"
    write_annotation(with_objects(ann, [o.__class__(**{**o.__dict__, "angle": 180.0, "extra": {}}) for o in ann.objects]),
                     path, whole_pixels=True)
    camera = read_calibration(calib, (480, 270))
    payload = create_app(root_copy).test_client().get(f"/api/frames/{ids[0]}").get_json()
    assert payload["source"] == "saved" and len(payload["boxes"]) == len(ann.objects)
    np.testing.assert_allclose(payload["P"], camera.P)
    for box, obj in zip(payload["boxes"], ann.objects):
        np.testing.assert_allclose(box_world_vertices(box), obj.vertex3d, atol=1e-6)
        label = label_from_box(camera, box)
        np.testing.assert_allclose(label.vertex2d, obj.vertex2d, atol=1e-4)  # the exact values again


def test_the_real_labelimg3d_reference_file_opens(svld3d_dir, tmp_path):
    root = tmp_path / "ref"
    for sub in ("Annotations", "Calib", "JPEGImages"):
        shutil.copytree(svld3d_dir / sub, root / sub)
    client = create_app(root).test_client()
    (frame,) = client.get("/api/info").get_json()["frames"]
    ann = read_annotation(root / "Annotations" / f"{frame['id']}.xml")
    payload = client.get(f"/api/frames/{frame['id']}").get_json()
    assert len(payload["boxes"]) == len(ann.objects) > 0
    for box, obj in zip(payload["boxes"], ann.objects):
        np.testing.assert_allclose(box_world_vertices(box), obj.vertex3d, atol=1e-6)
    assert client.post(f"/api/frames/{frame['id']}/save", json={"boxes": payload["boxes"]}).status_code == 200
    saved = read_annotation(root / "Annotations" / f"{frame['id']}.xml")
    for old, new in zip(ann.objects, saved.objects, strict=True):
        np.testing.assert_allclose(new.vertex3d, old.vertex3d, atol=1e-6)
        assert np.abs(new.vertex2d - old.vertex2d).max() < 1.5  # LabelImg-3D wrote whole pixels
        assert new.angle == old.angle  # kept: LabelImg-3D's veh_angle is not a function of vertex3d (0.6 deg here)


def test_horizon_and_grid_follow_the_camera(root_copy, scene_camera):
    from centerloc3d.annotate.store import horizon_segment, road_grid

    camera = scene_camera("A")  # horizon inside the image
    seg = np.array(horizon_segment(camera))
    a, b, c = camera.horizon()
    np.testing.assert_allclose(seg @ [a, b] + c, 0.0, atol=1e-6)
    vp = camera.vanishing_point()
    assert abs(a * vp[0] + b * vp[1] + c) < 1e-6
    grid = road_grid(camera)
    x0 = next(line for line in grid["lines"] if line["axis"] == "x" and line["value"] == 0.0)
    pts = np.array(x0["points"])
    world = camera.backproject(pts)
    np.testing.assert_allclose(world[:, 0], 0.0, atol=0.05)  # the points are rounded to 0.01 px
    # the generated frames look down steeply: the horizon lies above the image
    frames_camera = read_calibration(next((root_copy / "Calib").glob("*.xml")), (480, 270))
    assert horizon_segment(frames_camera) is None


def test_a_bad_checkpoint_leaves_the_frames_to_label_by_hand(root_copy, tmp_path):
    ids = frame_ids(root_copy)
    (root_copy / "Annotations" / f"{ids[0]}.xml").unlink()
    bad = tmp_path / "broken.pt"
    bad.write_bytes(b"not a checkpoint")
    client = create_app(root_copy, checkpoint=bad).test_client()
    payload = client.get(f"/api/frames/{ids[0]}").get_json()
    assert payload["boxes"] == [] and payload["source"] == "new"
    assert payload["warning"].startswith(f"no pre-annotation: checkpoint {bad}: cannot be loaded")
    r = client.post(f"/api/frames/{ids[0]}/predict", json={})
    assert r.status_code == 400 and "cannot be loaded" in r.get_json()["error"]


def test_vertices_that_are_no_box_are_flagged(root_copy):
    ids = frame_ids(root_copy)
    path = root_copy / "Annotations" / f"{ids[0]}.xml"
    ann = read_annotation(path)
    ann.objects[0].vertex3d = ann.objects[0].vertex3d[[1, 0, 3, 2, 5, 4, 7, 6]]  # the other side's order
    write_annotation(ann, path)
    payload = create_app(root_copy).test_client().get(f"/api/frames/{ids[0]}").get_json()
    assert "object(s) [0] is not a box standing on the road in the official vertex order" in payload["warning"]
    ok = create_app(root_copy).test_client().get(f"/api/frames/{ids[1]}").get_json()
    assert ok["warning"] is None
