"""Scene configs: the shipped scenes load, bad files are refused with the file and the key."""
import math
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.config_schema import ConfigError
from centerloc3d.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "scenes"
PAPER = {  # docs/architecture.md "Reference scenes", Table 4 of the paper
    "A": (2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080), (120, 25)),
    "B": (3994.17, 0.15717, 0.35346, 8.07100, (1920, 1080), (120, 25)),
    "C": (3384.25, 0.26295, -0.24869, 8.12649, (1920, 1080), (60, 15)),
    "D": (3743.78, 0.11225, -0.07516, 7.35340, (1080, 720), (80, 10)),
    "E": (1142.26, 0.33372, 0.14387, 7.16644, (1080, 720), (60, 10)),
}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_paper_scenes_match_table_4(name):
    scene = load_scene(SCENES / f"{name}.yaml")
    f, tilt, pan, h, size, region = PAPER[name]
    cam = scene.camera_model()
    assert (cam.focal, cam.tilt, cam.pan, cam.height, cam.image_size) == (f, tilt, pan, h, size)
    assert (scene.region.along, scene.region.across) == region


REFERENCE = SCENES.parent.parent / "shared" / "reference"
NEEDS_REFERENCE = pytest.mark.skipif(not REFERENCE.is_dir(), reason=f"real reference files not found at {REFERENCE}")
ALL_SCENES = [pytest.param(p, id=p.stem, marks=NEEDS_REFERENCE if "shared/reference" in p.read_text() else ())
              for p in sorted(SCENES.glob("*.yaml"))]


@pytest.mark.parametrize("path", ALL_SCENES)
def test_every_scene_loads_and_its_road_is_in_view(path):
    scene = load_scene(path)
    cam = scene.camera_model()
    x0, x1, y0, y1 = scene.region_bounds(cam)
    # the middle of every lane at the middle of the region is in the image
    for x, _ in scene.road.lane_centers():
        u, v = cam.project([[x, 0.5 * (y0 + y1), 0.0]])[0]
        assert 0 <= u < cam.image_size[0] and 0 <= v < cam.image_size[1], (path.name, x)


def test_edge_pan0_has_pan_exactly_zero():
    cam = load_scene(SCENES / "edge_pan0.yaml").camera_model()
    assert cam.pan == 0.0
    assert not np.isfinite(cam.to_vanishing_points()["vp2"]).all()


def write(tmp_path, text):
    p = tmp_path / "scene.yaml"
    p.write_text(text)
    return p


BASE = """name: t
camera: {{focal: {focal}, tilt: 0.18, pan: 0.1, height: 10, image_size: [1920, 1080]}}
region: {{along: 100, across: 20}}
road:
  carriageways: [{{lanes: {lanes}, direction: away, offset: 0.0}}]
{extra}"""


def test_valid_minimal_scene(tmp_path):
    scene = load_scene(write(tmp_path, BASE.format(focal=2000, lanes=2, extra="")))
    assert scene.traffic.style == "box" and scene.road.lane_width == 3.5


@pytest.mark.parametrize("focal,lanes,extra,key", [
    (0, 2, "", "camera.focal"),
    (-5, 2, "", "camera.focal"),
    (2000, 0, "", "road.carriageways[0].lanes"),
    (2000, 2, "colour: red\n", "colour"),
    (2000, 2, "traffic: {vehicles: many}\n", "traffic.vehicles"),
    (2000, 2, "traffic: {mix: {Car: 1, Tank: 1}}\n", "traffic.mix.Tank"),
    (2000, 2, "traffic: {style: fancy}\n", "traffic.style"),
    (2000, 2, "appearance: {sun_elevation: [70, 20]}\n", "appearance.sun_elevation"),
    ("nan", 2, "", "camera.focal"),
])
def test_bad_values_name_the_file_and_key(tmp_path, focal, lanes, extra, key):
    path = write(tmp_path, BASE.format(focal=focal, lanes=lanes, extra=extra))
    with pytest.raises(ConfigError) as info:
        load_scene(path)
    assert str(path) in str(info.value) and f"'{key}'" in str(info.value)
    assert "\n" not in str(info.value)


def test_region_the_camera_cannot_see_is_refused(tmp_path):
    path = write(tmp_path, BASE.format(focal=2000, lanes=2, extra="").replace(
        "region: {along: 100, across: 20}", "region: {along: 50, across: 20, start: 0, center_x: -400}"))
    with pytest.raises(ConfigError, match="'region'"):
        load_scene(path)


def test_tilt_must_stay_below_half_pi(tmp_path):
    path = write(tmp_path, BASE.format(focal=2000, lanes=2, extra="").replace("tilt: 0.18", f"tilt: {math.pi / 2}"))
    with pytest.raises(ConfigError, match="camera.tilt"):
        load_scene(path)


def test_scene_hash_ignores_file_name_but_not_content(tmp_path):
    a = load_scene(write(tmp_path, BASE.format(focal=2000, lanes=2, extra="")))
    (tmp_path / "other.yaml").write_text(BASE.format(focal=2000, lanes=2, extra=""))
    b = load_scene(tmp_path / "other.yaml")
    (tmp_path / "third.yaml").write_text(BASE.format(focal=2001, lanes=2, extra=""))
    c = load_scene(tmp_path / "third.yaml")
    assert a.config_hash() == b.config_hash() != c.config_hash()


def test_camera_from_calibration_file(tmp_path, reference_dir):
    calib = reference_dir / "svld3d" / "Calib" / "session0_centre_calibParams.xml"
    path = write(tmp_path, f"""name: real
camera: {{calib_file: {calib}, image_size: [1920, 1080]}}
region: {{along: 100, across: 20}}
road:
  carriageways: [{{lanes: 2, direction: away, offset: 2.0}}]
""")
    cam = load_scene(path).camera_model()
    assert cam.focal == pytest.approx(2878.13134765625) and cam.height == pytest.approx(10.11908203125)


def test_carriageway_at_picks_the_nearest_centre_line():
    """A_real's road before 2026-12-24, by hand: toward 3.24 + 3 x 3.48 (centre 8.46 m), away 18.75 + 2 x 3.48
    (centre 22.23 m); halfway between the centre lines is 15.345 m."""
    from centerloc3d.scene import Carriageway, RoadSection

    road = RoadSection(carriageways=(Carriageway(3, "toward", 3.24), Carriageway(2, "away", 18.75)), lane_width=3.48)
    for x, direction in ((0.0, "toward"), (8.46, "toward"), (15.34, "toward"), (15.35, "away"), (22.23, "away"),
                         (40.0, "away")):
        assert road.carriageway_at(x).direction == direction, x


def test_a_carriageways_own_lane_width_by_hand():
    """A_real's road as it is now: toward 3.24 + 3 x 3.48 m, away 16.57 + 3 x 2.83 m (its own lane_width): lane
    centres 4.98, 8.46, 11.94 and 17.985, 20.815, 23.645 m, the road 3.24-25.06 m, the carriageways' centre lines
    8.46 and 20.815 m (halfway 14.6375 m); a carriageway reaching into the next by its own width is refused."""
    from centerloc3d.scene import Carriageway, RoadSection

    road = RoadSection(carriageways=(Carriageway(3, "toward", 3.24), Carriageway(3, "away", 16.57, lane_width=2.83)),
                       lane_width=3.48)
    road.check()
    assert [x for x, _ in road.lane_centers()] == pytest.approx([4.98, 8.46, 11.94, 17.985, 20.815, 23.645])
    assert [d for _, d in road.lane_centers()] == [-1, -1, -1, 1, 1, 1]
    assert road.lane_widths() == [3.48, 3.48, 3.48, 2.83, 2.83, 2.83]
    assert road.extent_x == pytest.approx((3.24, 25.06))
    for x, direction in ((14.63, "toward"), (14.64, "away"), (25.0, "away")):
        assert road.carriageway_at(x).direction == direction, x
    wide = RoadSection(carriageways=(Carriageway(3, "toward", 3.24, lane_width=4.5), Carriageway(3, "away", 16.57)),
                       lane_width=3.48)
    with pytest.raises(ValueError, match="overlap"):
        wide.check()


def test_a_carriageways_lane_width_is_checked_naming_the_key(tmp_path):
    text = (SCENES / "A.yaml").read_text()
    assert "direction: toward" in text
    bad = tmp_path / "A.yaml"
    bad.write_text(text.replace("direction: toward", "direction: toward, lane_width: 1.0", 1))
    with pytest.raises(ConfigError, match="lane_width"):
        load_scene(bad)


def test_direction_at_is_parked_off_the_road_and_its_shoulders():
    """The same road with 1 m shoulders: the driveable road spans 3.24-25.71 m, so 2.24-26.71 m has a direction."""
    from centerloc3d.scene import Carriageway, RoadSection

    road = RoadSection(carriageways=(Carriageway(3, "toward", 3.24), Carriageway(2, "away", 18.75)), lane_width=3.48,
                       shoulder=1.0)
    for x, direction in ((0.06, "parked"), (2.23, "parked"), (2.25, "toward"), (15.35, "away"), (26.70, "away"),
                         (26.72, "parked"), (40.0, "parked")):
        assert road.direction_at(x) == direction, x
