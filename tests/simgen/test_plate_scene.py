"""Synthetic vehicles over a real background plate: compositing, road mask, exact labels, bad input, the Brno example."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from centerloc3d.config_schema import ConfigError
from centerloc3d.geometry import project_points
from centerloc3d.io.svld3d import DatasetLayout, read_annotation, read_calibration
from centerloc3d.scene import load_scene
from simgen.background import composite, scene_background
from simgen.check import check_dataset
from simgen.dataset import generate
from simgen.frame import frame_streams
from simgen.traffic import on_road, sample_traffic
from simgen.world import build_world

ROOT = Path(__file__).resolve().parents[2]
W, H = 480, 270
# camera effects switched off: the frame before JPEG encoding is the composite itself
NEUTRAL = "appearance: {noise_std: [0, 0], blur: [0, 0], exposure: [1, 1], jpeg_quality: [100, 100]}\n"


def textured_plate(seed: int = 0) -> np.ndarray:
    """A ``(H, W, 3)`` uint8 RGB image with gradients and noise (no two neighbours alike)."""
    g = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    base = np.stack([xx * 200 // W, yy * 200 // H, (xx + yy) % 97 + 60], -1)
    return np.clip(base + g.integers(0, 50, size=(H, W, 3)), 0, 255).astype(np.uint8)


def write_plate_scene(folder: Path, plate: np.ndarray | None = None, mask: np.ndarray | None = None,
                      extra: str = NEUTRAL) -> Path:
    """``folder/plate_scene.yaml``: the small test scene (tests/simgen/conftest.py) over a plate, lower half road."""
    plate = textured_plate() if plate is None else plate
    if mask is None:
        mask = np.zeros((H, W), np.uint8)
        mask[H // 2:] = 255  # the lower half is road
    cv2.imwrite(str(folder / "plate.png"), cv2.cvtColor(plate, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "road.png"), mask)
    path = folder / "plate_scene.yaml"
    small = (folder / "small.yaml").read_text()  # written by the small_scene fixture
    path.write_text(small.replace("name: small", "name: plated")
                    + "background: {plate: plate.png, road_mask: road.png}\n" + extra)
    return path


@pytest.fixture
def plate_scene(tmp_path, small_scene) -> Path:
    return write_plate_scene(small_scene.parent)


def test_composite_is_the_plate_where_nothing_is_drawn():
    g = np.random.default_rng(1)
    plate = g.integers(0, 256, size=(20, 30, 3), dtype=np.uint8)
    color = g.integers(0, 256, size=(20, 30, 3), dtype=np.uint8)
    coverage = np.zeros((20, 30), np.uint8)
    coverage[5:10, 5:10] = 255
    coverage[12, 3:20] = 128
    color[coverage == 0] = 0  # premultiplied: nothing drawn is transparent black
    color[coverage == 128] //= 2
    out = composite(plate, color, coverage)
    assert np.array_equal(out[coverage == 0], plate[coverage == 0])
    assert np.array_equal(out[coverage == 255], color[coverage == 255])
    half = coverage == 128
    expect = color[half] + (1 - 128 / 255) * plate[half].astype(np.float64)
    assert np.abs(out[half] - expect).max() <= 0.5 + 1e-6
    with pytest.raises(ValueError, match="composite"):
        composite(plate, color[:, :-1], coverage)


def test_plate_frame_shows_the_plate_except_under_vehicles(plate_scene):
    from simgen.frame import make_frame
    from simgen.render import Renderer

    scene = load_scene(plate_scene)
    cam = scene.camera_model()
    plate = textured_plate()
    assert build_world(scene, (0.0, 50.0), np.random.default_rng(0), plate=True).surfaces == []
    seen = 0
    with Renderer(cam.image_size) as renderer:
        for index in range(3):
            frame = make_frame(scene, cam, 5, index, renderer)
            near = cv2.dilate((frame.instances > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
            assert np.array_equal(frame.image[~near], plate[~near]), index  # no terrain, road, props or sky
            inner = cv2.erode((frame.instances > 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            if inner.any():
                differs = np.any(frame.image[inner] != plate[inner], axis=-1)
                assert differs.mean() > 0.95, (index, differs.mean())
                seen += int(inner.sum())
    assert seen > 500, "the test scene should show vehicles"


def test_plate_dataset_xml_round_trips_and_vehicles_stay_on_the_mask(tmp_path, plate_scene):
    out = tmp_path / "ds"
    generate(plate_scene, 4, out, seed=3, progress=False)
    report = check_dataset(out)
    assert report.ok, report.errors[:5]
    assert report.max_reprojection_px < 1e-3  # vertex3d and vertex2d come from one camera: the XML/Calib round trip
    assert sum(report.objects.values()) >= 3
    layout = DatasetLayout(out)
    cam = read_calibration(layout.calibration("plated"), (W, H))
    mask = cv2.imread(str(plate_scene.parent / "road.png"), cv2.IMREAD_GRAYSCALE) > 127
    for iid in layout.annotation_ids():
        for obj in read_annotation(layout.annotation(iid)).objects:
            bottom_centre = obj.vertex3d[:4].mean(0)
            for u, v in (obj.base_point, project_points(cam.P, bottom_centre[None])[0]):
                assert mask[int(np.floor(v + 0.5)), int(np.floor(u + 0.5))], (iid, u, v)


def test_plate_frames_are_deterministic_and_shards_add_up(tmp_path, plate_scene):
    full, sharded = tmp_path / "full", tmp_path / "sharded"
    generate(plate_scene, 3, full, seed=4, progress=False)
    generate(plate_scene, 3, sharded, seed=4, shard=(0, 2), progress=False)
    generate(plate_scene, 3, sharded, seed=4, shard=(1, 2), progress=False)
    files = lambda root: {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
                          if p.is_file() and p.name != "manifest.json"}
    assert files(full) == files(sharded)


def test_road_mask_keeps_only_vehicles_on_road_pixels(plate_scene):
    scene = load_scene(plate_scene)
    cam = scene.camera_model()
    mask = scene_background(scene, cam.image_size).road_mask
    kept = total = 0
    for index in range(20):
        free = sample_traffic(scene, cam, frame_streams(0, index)["traffic"])
        masked = sample_traffic(scene, cam, frame_streams(0, index)["traffic"], road_mask=mask)
        assert all(on_road(cam, v, mask) for v in masked)
        assert set(masked) >= {v for v in free if on_road(cam, v, mask)}  # nothing on the road is lost
        kept, total = kept + len(masked), total + len(free)
    assert 0 < kept < total


def test_plate_of_another_size_is_refused(tmp_path, small_scene):
    path = write_plate_scene(tmp_path, plate=np.zeros((100, 200, 3), np.uint8))
    with pytest.raises(ConfigError, match=r"'background\.plate'.*200x100.*480x270"):
        load_scene(path)
    path = write_plate_scene(tmp_path, mask=np.full((H, W + 2), 255, np.uint8))
    with pytest.raises(ConfigError, match=r"'background\.road_mask'"):
        load_scene(path)
    (tmp_path / "plate.png").unlink()
    with pytest.raises(ConfigError, match=r"'background\.plate'.*plate\.png.*not found"):
        load_scene(path)


def test_config_hash_follows_the_plate_bytes(tmp_path, small_scene):
    path = write_plate_scene(tmp_path)
    a = load_scene(path).config_hash()
    write_plate_scene(tmp_path, plate=textured_plate(seed=1))
    assert load_scene(path).config_hash() != a


def test_brno_example_without_the_shared_files_names_the_missing_file(tmp_path):
    copy = tmp_path / "scenes" / "brno_example.yaml"
    copy.parent.mkdir()
    copy.write_text((ROOT / "scenes" / "brno_example.yaml").read_text())
    with pytest.raises(ConfigError, match="system_dubska_optimal_calib.json.*not found"):
        load_scene(copy)


def test_brno_example_frame_generates_and_checks(tmp_path, reference_dir):
    import json

    scene = load_scene(ROOT / "scenes" / "brno_example.yaml")
    cam = scene.camera_model()
    calib = json.loads((reference_dir / "brnocompspeed/session0_left/system_dubska_optimal_calib.json").read_text())
    vp1 = calib["camera_calibration"]["vp1"]
    assert np.allclose(cam.vanishing_point((0.0, 1.0, 0.0)), vp1, atol=1e-6)  # lanes along +y run to vp1
    out = tmp_path / "ds"
    generate(ROOT / "scenes" / "brno_example.yaml", 1, out, seed=0, progress=False)
    report = check_dataset(out)
    assert report.ok, report.errors[:5]
    assert report.max_reprojection_px < 1e-3 and sum(report.objects.values()) >= 1
    ann = read_annotation(out / "Annotations" / "brno_example_000000.xml")
    mask = cv2.imread(str(reference_dir / "brnocompspeed/session0_left/video_mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    for obj in ann.objects:
        u, v = obj.base_point
        assert mask[int(np.floor(v + 0.5)), int(np.floor(u + 0.5))]
    image = cv2.imread(str(out / "JPEGImages" / "brno_example_000000.jpg"))
    plate = cv2.imread(str(reference_dir / "brnocompspeed/session0_left/screen.png"))
    assert image.shape == plate.shape == (1080, 1920, 3)
    far_from_vehicles = np.ones(mask.shape, bool)
    for obj in ann.objects:
        x, y, w, h = obj.bbox2d
        far_from_vehicles[max(int(y) - 3, 0):int(y + h) + 4, max(int(x) - 3, 0):int(x + w) + 4] = False
    # only camera effects (noise <= 1.5, blur <= 0.4, exposure 0.95-1.05) and JPEG separate the frame from the plate there
    diff = np.abs(image.astype(np.int16) - plate.astype(np.int16))[far_from_vehicles]
    assert np.median(diff) <= 16


def test_road_mask_reads_white_as_road(tmp_path):
    from centerloc3d.io.files import DataFormatError
    from centerloc3d.io.plates import read_road_mask

    m = np.zeros((H, W), np.uint8)
    m[200:, 100:] = 1  # a 0/1 image
    cv2.imwrite(str(tmp_path / "01.png"), m)
    cv2.imwrite(str(tmp_path / "0255.png"), m * 255)
    a, b = read_road_mask(tmp_path / "01.png", (W, H)), read_road_mask(tmp_path / "0255.png", (W, H))
    assert np.array_equal(a, b) and a.sum() == (H - 200) * (W - 100)
    cv2.imwrite(str(tmp_path / "black.png"), np.zeros((H, W), np.uint8))
    with pytest.raises(DataFormatError, match="no road"):
        read_road_mask(tmp_path / "black.png", (W, H))
