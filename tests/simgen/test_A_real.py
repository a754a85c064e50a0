"""Scene A over its real view (scenes/A_real.yaml): the still plate, the official camera, the lanes, one real render.

Uses the real stills in ../shared/reference (skips with the reason when absent). The plate is built here
by the real command (``centerloc3d brno plate --images``) into a temporary folder; the scene is loaded
from a copy that points at it, so the tests do not depend on runs/.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.config_schema import ConfigError
from centerloc3d.io.svld3d import DatasetLayout, read_annotation
from centerloc3d.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
# tests/vehicle_meshes (no __init__.py) on sys.path would shadow the editable-installed vehicle_meshes
# package as a namespace package when this module renders first in a session: the repository root first
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
SCENE = ROOT / "scenes" / "A_real.yaml"
STILLS = ("svld3d/JPEGImages/session0_center_000000.jpg", "real_frames_sceneA/session0_center_005213.jpg",
          "real_frames_sceneA/session0_center_005826.jpg", "real_frames_sceneA/brno_session0_center_screen.png")


@pytest.fixture(scope="module")
def stills(reference_dir):
    paths = [reference_dir / s for s in STILLS]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"real stills of scene A not found: {', '.join(missing)}")
    return paths


@pytest.fixture(scope="module")
def plate_file(stills, tmp_path_factory) -> Path:
    """The plate built by the command line (BGR PNG)."""
    from centerloc3d.cli import main

    out = tmp_path_factory.mktemp("plate") / "A_real_plate.png"
    assert main(["brno", "plate", "--images", *map(str, stills), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def scene_copy(plate_file, reference_dir) -> Path:
    """scenes/A_real.yaml with its calibration and plate paths made absolute (the reference and the test plate)."""
    text = SCENE.read_text()
    calib = reference_dir / "svld3d/Calib/session0_centre_calibParams.xml"
    text = text.replace("../../shared/reference/svld3d/Calib/session0_centre_calibParams.xml", str(calib))
    text = text.replace("plate: ../runs/plates/A_real_plate.png", f"plate: {plate_file}")
    path = plate_file.parent / "A_real.yaml"
    path.write_text(text)
    return path


def _labelled_box(reference_dir):
    ann = read_annotation(reference_dir / "svld3d/Annotations/session0_center_000000.xml")
    x, y, w, h = (int(round(v)) for v in ann.objects[0].bbox2d)
    return np.s_[y:y + h, x:x + w]


def test_plate_has_no_vehicle_where_the_frames_disagree(plate_file, stills, reference_dir):
    plate = cv2.imread(str(plate_file)).astype(np.float32)
    frames = np.stack([cv2.imread(str(p)) for p in stills]).astype(np.float32)
    # exposure of each still against the first, from the whole image (independent of the plate's own fit)
    frames *= (frames[0].mean(axis=(0, 1)) / frames.mean(axis=(1, 2)))[:, None, None, :]
    road = cv2.imread(str(reference_dir / "real_frames_sceneA/brno_session0_center_video_mask.png"),
                      cv2.IMREAD_GRAYSCALE) > 127
    disagree = road & ((frames.max(axis=0) - frames.min(axis=0)).max(axis=-1) > 60)  # a vehicle in some frame
    assert disagree.sum() > 20000, "the stills should show traffic on the road"
    close = (np.abs(frames - plate[None]).max(axis=-1) <= 30).sum(axis=0)  # frames agreeing with the plate
    assert (close[disagree] >= 2).mean() > 0.97, (close[disagree] >= 2).mean()
    # the one labelled car of session0_center_000000: gone from the plate, which shows the road of the
    # still that has none there (session0_center_005826); a plain 4-frame median keeps a ghost of it
    box = _labelled_box(reference_dir)
    car, empty = frames[0][box], frames[2][box]
    assert np.abs(car - empty).mean() > 30
    assert np.median(np.abs(plate[box] - empty)) < 8, np.median(np.abs(plate[box] - empty))
    median = np.median(frames, axis=0)
    assert np.median(np.abs(median[box] - empty)) > np.median(np.abs(plate[box] - empty)) + 5


def test_A_real_camera_is_the_official_calibration(scene_copy, reference_dir):
    import defusedxml.ElementTree as ET

    root = ET.parse(str(reference_dir / "svld3d/Calib/session0_centre_calibParams.xml")).getroot()
    f, tilt, pan, h = (float(root.find(t).text) for t in ("f", "fi", "theta", "h"))
    h /= 1000.0  # mm
    K = np.array([[f, 0, 960.0], [0, f, 540.0], [0, 0, 1]])
    s, c, st, ct = math.sin(tilt), math.cos(tilt), math.sin(pan), math.cos(pan)
    R = np.array([[ct, -st, 0], [-s * st, -s * ct, -c], [c * st, c * ct, -s]])  # the paper's R (docs/architecture.md, "One camera model")
    P = K @ R @ np.hstack([np.eye(3), [[0], [0], [-h]]])
    scene = load_scene(scene_copy)
    cam = scene.camera_model()
    assert cam.image_size == (1920, 1080)
    np.testing.assert_allclose(cam.P / cam.P[2, 3], P / P[2, 3], rtol=1e-9, atol=1e-9)
    x0, x1, y0, y1 = scene.region_bounds(cam)
    assert (x1 - x0, y1 - y0) == (25.0, 120.0)  # the paper's region for scene A
    assert scene.background_paths()[0] == Path(str(scene_copy.parent / "A_real_plate.png"))


def test_A_real_without_its_plate_says_how_to_build_it(tmp_path, reference_dir):
    calib = reference_dir / "svld3d/Calib/session0_centre_calibParams.xml"
    copy = tmp_path / "scenes" / "A_real.yaml"
    copy.parent.mkdir()
    copy.write_text(SCENE.read_text().replace("../../shared/reference/svld3d/Calib/session0_centre_calibParams.xml",
                                              str(calib)))
    with pytest.raises(ConfigError, match=r"'background\.plate'.*A_real_plate\.png.*not found.*brno plate --images"):
        load_scene(copy)


def test_A_real_without_the_reference_names_the_calibration(tmp_path):
    copy = tmp_path / "scenes" / "A_real.yaml"
    copy.parent.mkdir()
    copy.write_text(SCENE.read_text())
    with pytest.raises(ConfigError, match=r"session0_centre_calibParams\.xml.*not found"):
        load_scene(copy)


def _bright_fraction(grey: np.ndarray, cam, x: float, ys: np.ndarray, tol_m: float) -> float:
    """Share of the road points ``(x, y, 0)`` whose image neighbourhood (``tol_m`` across) holds a marking pixel.

    A marking pixel is at least 35 grey levels above the median of a +-1 m strip across the road there.
    """
    hits = 0
    for y in ys:
        xs = np.linspace(x - 1.0, x + 1.0, 81)
        uv = cam.project(np.column_stack([xs, np.full_like(xs, y), np.zeros_like(xs)]))
        u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        values = grey[np.clip(v, 0, grey.shape[0] - 1), np.clip(u, 0, grey.shape[1] - 1)].astype(np.float32)
        near = np.abs(xs - x) <= tol_m
        hits += bool((values[near] >= np.median(values) + 35).any())
    return hits / len(ys)


def test_A_real_lanes_lie_on_the_real_markings(scene_copy, plate_file):
    scene = load_scene(scene_copy)
    cam = scene.camera_model()
    grey = cv2.cvtColor(cv2.imread(str(plate_file)), cv2.COLOR_BGR2GRAY)
    near, far = scene.road.carriageways
    w, w_far = scene.road.width_of(near), scene.road.width_of(far)
    assert (near.direction, near.lanes, far.direction, far.lanes) == ("toward", 3, "away", 3)
    ys = np.arange(40.0, 100.0, 1.0)  # the middle of the region, where the stills are sharp
    solid = [near.offset, near.offset + 3 * w]
    # the far side's lines: its two dividers and its right edge (its left edge, beside the rail, is too faint)
    dashed = [near.offset + w, near.offset + 2 * w] + [far.offset + k * w_far for k in (1, 2, 3)]
    for x in solid:
        assert _bright_fraction(grey, cam, x, ys, 0.25) > 0.8, x
    for x in dashed:  # 3 m dashes with gaps: a fair share of the samples falls on paint
        assert _bright_fraction(grey, cam, x, ys, 0.25) > 0.2, x
    # and the test can fail: the lanes' centres (plain asphalt) hold no marking (the far left lane's centre, 17.99 m,
    # lies beside where the central guard rail's bright top back-projects, ~18 m: 0.10 of its samples)
    for x, _ in scene.road.lane_centers():
        assert _bright_fraction(grey, cam, x, ys, 0.25) < 0.15, x


def test_A_real_frame_renders_over_the_plate_with_exact_labels(scene_copy, plate_file, tmp_path):
    from simgen.check import check_dataset
    from simgen.dataset import generate
    from test_render_vs_label import convex_hull, rasterize_at_pixel_centres

    out = tmp_path / "ds"
    generate(scene_copy, 1, out, seed=2, masks=True, progress=False)
    report = check_dataset(out)
    assert report.ok, report.errors[:5]
    assert report.max_reprojection_px < 1e-3
    layout = DatasetLayout(out)
    (iid,) = layout.annotation_ids()
    ann = read_annotation(layout.annotation(iid))
    assert len(ann.objects) >= 3
    P = load_scene(scene_copy).camera_model().P
    masks = cv2.imread(str(out / "Masks" / f"{iid}.png"), cv2.IMREAD_UNCHANGED)
    contained = full = 0
    for k, obj in enumerate(ann.objects, 1):
        my, mx = np.nonzero(masks == k)
        if len(mx) == 0:
            continue
        hom = np.column_stack([obj.vertex3d, np.ones(8)]) @ P.T
        poly = convex_hull(hom[:, :2] / hom[:, 2:])
        x0, y0 = int(min(mx.min(), poly[:, 0].min())) - 1, int(min(my.min(), poly[:, 1].min())) - 1
        x1, y1 = int(max(mx.max(), poly[:, 0].max())) + 2, int(max(my.max(), poly[:, 1].max())) + 2
        own = rasterize_at_pixel_centres(poly, x0, y0, x1, y1)
        win = np.zeros_like(own)
        win[my - y0, mx - x0] = True
        # every rendered pixel of the vehicle lies in its labelled box (occluded or not) ...
        grown = cv2.dilate(own.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert grown[win].mean() >= 0.999, (k, obj.type, grown[win].mean())
        contained += 1
        if float(obj.extra["visibility"]) >= 1.0 and float(obj.extra["truncation"]) == 0.0:
            # ... and a fully visible one fills it
            assert (own & win).sum() / (own | win).sum() >= 0.99, (k, obj.type)
            full += 1
    assert contained >= 3
    image = cv2.imread(str(out / "JPEGImages" / f"{iid}.jpg")).astype(np.int16)
    plate = cv2.imread(str(plate_file)).astype(np.int16)
    far = cv2.dilate((masks > 0).astype(np.uint8), np.ones((9, 9), np.uint8)) == 0
    assert np.median(np.abs(image - plate)[far]) <= 6  # off the vehicles the frame is the real plate
    assert np.median(np.abs(image - plate)[masks > 0]) > 10  # on them, rendered vehicles


def test_A_real_occluders_stand_between_the_carriageways_in_front_of_the_far_lanes(scene_copy, plate_file):
    """scenes/overrides/A_real_occluders.yaml (tried, not the demo's: the scene itself lists none) merged into A_real."""
    import yaml

    from centerloc3d.config_schema import load_yaml
    from centerloc3d.engine.config import merge_config
    from centerloc3d.geometry import box_vertices, project_points
    from simgen.background import occluder_boxes

    assert load_scene(scene_copy).background.occluders == ()
    merged = scene_copy.parent / "A_real_occluded.yaml"
    merged.write_text(yaml.safe_dump(merge_config(load_yaml(scene_copy),
                                                  load_yaml(ROOT / "scenes" / "overrides" / "A_real_occluders.yaml"))))
    scene = load_scene(merged)
    cam = scene.camera_model()
    near, far = scene.road.carriageways
    near_edge, far_edge = near.offset + 3 * scene.road.width_of(near), far.offset
    boxes = occluder_boxes(scene)
    assert len(boxes) >= 2
    for center, dims in boxes:
        x0, x1 = center[0] - dims[1] / 2, center[0] + dims[1] / 2
        # in the central reservation (the rail at the far lanes' edge), or overhead (sign boards over the lane's edge)
        assert near_edge < x0 and (x1 < far_edge + 0.5 or center[2] - dims[2] / 2 >= 3.0), (center, dims)
        uv = project_points(cam.P, box_vertices(center, dims, 0.0))  # and in the picture
        assert (uv[:, 0].max() > 0) and (uv[:, 0].min() < cam.image_size[0]) and (uv[:, 1].max() > 0)
    # the rail hides the near side's lower part of a car in the far left lane: the ray from the camera to the road at
    # the lane's centre minus 0.8 m meets the rail's plane below its top and above its bottom...
    (rail_c, rail_d), = [(c, d) for c, d in boxes if d[0] > 100]
    eye = cam.center

    def height_at_rail(x):  # of the ray from the camera to the road at lateral position x (m), where it passes the rail
        return eye[2] * (1 - (rail_c[0] - eye[0]) / (x - eye[0]))

    top, bottom = rail_c[2] + rail_d[2] / 2, rail_c[2] - rail_d[2] / 2
    assert bottom - 0.3 < height_at_rail(scene.road.lane_centers()[3][0] - 0.8) < top
    # ... and none of the middle lane's
    assert height_at_rail(scene.road.lane_centers()[4][0] - 0.8) > top
