"""Parked vehicles of a plate (``background.parked``): labelled in every frame, shown by the plate, occluding."""
import numpy as np
import pytest

from centerloc3d.config_schema import ConfigError
from centerloc3d.geometry import box_vertices, project_points
from centerloc3d.scene import load_scene
from simgen.check import check_dataset
from simgen.dataset import generate
from simgen.frame import frame_streams, hide_plate_objects, make_frame
from simgen.traffic import footprints_overlap, parked_vehicles, sample_traffic

from tests.simgen.test_plate_scene import NEUTRAL, textured_plate, write_plate_scene

# in the middle of the near carriageway's second lane (x 4.0-7.5 m), 45 m out: traffic queues around it
PARKED = "  parked: [{type: Car, center: [5.75, 45.0], dims: [4.4, 1.8, 1.5]}]\n"


@pytest.fixture
def parked_scene(small_scene):
    path = write_plate_scene(small_scene.parent, extra=NEUTRAL.replace(
        "appearance:", "traffic: {vehicles: [10, 14], congestion: [0.3, 0.8]}\nappearance:"))
    text = path.read_text().replace("background: {plate: plate.png, road_mask: road.png}\n",
                                    "background:\n  plate: plate.png\n" + PARKED)
    path.write_text(text)
    return path


@pytest.mark.parametrize("key", ["parked", "occluders"])
def test_the_plates_own_objects_need_a_plate(small_scene, key):
    from tests.simgen.test_occluders import WALL

    path = small_scene.parent / "no_plate.yaml"
    path.write_text(small_scene.read_text() + "background:\n" + {"parked": PARKED, "occluders": WALL}[key])
    with pytest.raises(ConfigError, match=rf"background\.{key}.*plate"):
        load_scene(path)


def test_traffic_keeps_clear_of_parked_vehicles(parked_scene):
    scene = load_scene(parked_scene)
    cam = scene.camera_model()
    (parked,) = parked_vehicles(scene)
    assert np.allclose(parked.center, [5.75, 45.0, 0.75]) and parked.yaw == 0.0
    queued_behind = 0
    for index in range(30):
        vehicles = sample_traffic(scene, cam, frame_streams(1, index)["traffic"])
        assert not any(footprints_overlap(v.footprint(), parked.footprint()) for v in vehicles), index
        queued_behind += sum(abs(v.center[0] - 5.75) < 1.0 and v.center[1] > 45.0 for v in vehicles)
    assert queued_behind > 0  # the lane beyond it is still used


def test_every_frame_labels_the_parked_vehicle_and_shows_the_plate_there(parked_scene):
    from simgen.render import Renderer

    scene = load_scene(parked_scene)
    cam = scene.camera_model()
    plate = textured_plate()
    truth = project_points(cam.P, box_vertices([5.75, 45.0, 0.75], [4.4, 1.8, 1.5], 0.0))
    hidden = 0
    with Renderer(cam.image_size) as renderer:
        for index in range(6):
            frame = make_frame(scene, cam, 2, index, renderer)
            objects = frame.annotation.objects
            parked = objects[-1]  # the parked vehicles follow the traffic
            np.testing.assert_allclose(parked.vertex2d, truth, atol=1e-3)
            k = len(objects)  # its instance id
            own = frame.instances == k
            assert own.any()
            assert np.array_equal(frame.image[own], plate[own]), index  # the plate shows it (effects switched off)
            shown = np.count_nonzero(own)
            vis = float(parked.extra["visibility"])
            assert vis <= 1.0
            hidden += vis < 0.98
            traffic = (frame.instances > 0) & (frame.instances < k)
            assert not np.array_equal(frame.image[traffic], plate[traffic])  # the traffic is drawn
            assert shown > 50
    assert hidden > 0  # a vehicle in front of it hid part of it in some frame


def test_hide_plate_objects_clears_the_parked_pixels_and_their_free_fringe_only():
    instances = np.zeros((8, 10), np.uint16)
    instances[2:6, 2:6] = 3          # the parked vehicle (ids from 3)
    instances[3:7, 5:8] = 1          # a traffic vehicle in front of part of it
    color = np.full((8, 10, 3), 200, np.uint8)
    coverage = np.full((8, 10), 255, np.uint8)
    hide_plate_objects(color, coverage, instances, first_id=3)
    traffic = instances == 1
    assert np.all(coverage[traffic] == 255) and np.all(color[traffic] == 200)
    assert np.all(coverage[instances == 3] == 0) and np.all(color[instances == 3] == 0)
    assert coverage[1, 1] == 0 and coverage[1, 6] == 0  # the empty fringe, diagonal and beside
    assert coverage[0, 0] == 255 and coverage[7, 9] == 255  # further away: untouched


def test_parked_dataset_passes_the_checks(tmp_path, parked_scene):
    out = tmp_path / "ds"
    generate(parked_scene, 3, out, seed=0, progress=False)
    report = check_dataset(out)
    assert report.ok, report.errors[:5]
    assert report.max_reprojection_px < 1e-3


def test_a_bad_parked_vehicle_is_refused_naming_its_field(parked_scene):
    for bad, message in (("dims: [4.4, 1.8, 1.5]", "dims: [0, 1.8, 1.5]"), ("type: Car", "type: Van")):
        path = parked_scene.parent / "bad_parked.yaml"
        path.write_text(parked_scene.read_text().replace(bad, message))
        field = "dims\\[0\\]" if "dims" in bad else "type"
        with pytest.raises(ConfigError, match=rf"background\.parked\[0\]\.{field}"):
            load_scene(path)
