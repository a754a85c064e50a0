"""Occluders of a plate (``background.occluders``): static things in front of lanes hide the vehicles behind them."""
import cv2
import numpy as np
import pytest

from centerloc3d.config_schema import ConfigError
from centerloc3d.geometry import box_vertices, project_points
from centerloc3d.scene import load_scene
from simgen.background import occluder_boxes

from tests.simgen.test_plate_scene import NEUTRAL, textured_plate, write_plate_scene

# the small scene's carriageways: toward x 0.5-7.5 m, away x 10.0-17.0 m; a 2.5 m wall between them, 20-100 m out,
# in front of the far carriageway's lanes (a ray from the camera, 10.1 m up at x = 0, to the road at x = 10.5 m
# passes x = 9 m 1.4 m up) and behind the near one's
WALL = "  occluders: [{name: wall, center: [9.0, 60.0], dims: [80.0, 0.2, 2.5]}]\n"
SHADOWED = NEUTRAL.replace("appearance: {", "traffic: {vehicles: [10, 14], congestion: [0.0, 0.3]}\n"
                                             "appearance: {contact_shadow: [0.8, 0.8], ")


@pytest.fixture
def walled_scenes(small_scene):
    """(plain, walled): the same plate scene without and with the wall (contact shadows on)."""
    plain = write_plate_scene(small_scene.parent, extra=SHADOWED)
    walled = plain.parent / "walled.yaml"
    walled.write_text(plain.read_text().replace("background: {plate: plate.png, road_mask: road.png}\n",
                                                "background:\n  plate: plate.png\n  road_mask: road.png\n" + WALL))
    return plain, walled


# that occluders need a plate: tests/simgen/test_parked.py (with the parked vehicles)


def test_a_bad_occluder_is_refused_naming_its_field(walled_scenes):
    _, walled = walled_scenes
    for bad, field in (("dims: [0.0, 0.2, 2.5]", r"dims\[0\]"), ("dims: [80.0, 0.2, 2.5], bottom: -1", "bottom"),
                       ("center: [9.0]", "center")):
        path = walled.parent / "bad.yaml"
        path.write_text(walled.read_text().replace(
            "dims: [80.0, 0.2, 2.5]" if "dims" in bad else "center: [9.0, 60.0]", bad))
        with pytest.raises(ConfigError, match=rf"background\.occluders\[0\]\.{field}"):
            load_scene(path)


def test_occluder_boxes_are_the_configured_boxes(walled_scenes):
    scene = load_scene(walled_scenes[1])
    ((center, dims),) = occluder_boxes(scene)
    np.testing.assert_allclose(center, [9.0, 60.0, 1.25])  # z: its bottom (0) + h / 2
    np.testing.assert_allclose(dims, [80.0, 0.2, 2.5])


def test_an_occluder_hides_the_vehicles_behind_it_and_only_those(walled_scenes):
    from simgen.frame import make_frame
    from simgen.render import Renderer

    plain, walled = (load_scene(p) for p in walled_scenes)
    cam = walled.camera_model()
    plate = textured_plate()
    w, h = cam.image_size
    ((center, dims),) = occluder_boxes(walled)
    wall = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(wall, cv2.convexHull(np.round(project_points(
        cam.P, box_vertices(center, dims, 0.0))).astype(np.int32)), 1)
    wall = cv2.erode(wall, np.ones((5, 5), np.uint8)).astype(bool)  # off its anti-aliased edges
    hidden_far = checked = 0
    with Renderer(cam.image_size) as renderer:
        for index in range(6):
            a, b = make_frame(plain, cam, 4, index, renderer), make_frame(walled, cam, 4, index, renderer)
            assert len(a.annotation.objects) == len(b.annotation.objects)
            assert b.instances.max() <= len(b.annotation.objects)  # the wall is in no mask
            near = np.zeros((h, w), bool)
            for k, (oa, ob) in enumerate(zip(a.annotation.objects, b.annotation.objects), 1):
                np.testing.assert_array_equal(oa.vertex3d, ob.vertex3d)  # the labels' boxes do not move
                va, vb = float(oa.extra["visibility"]), float(ob.extra["visibility"])
                if oa.vertex3d[:, 0].max() < 7.6:  # the near carriageway: in front of the wall
                    assert vb == va, (index, k)
                    own = cv2.erode((a.instances == k).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
                    assert np.array_equal(a.image[own], b.image[own]), (index, k)  # drawn as before
                    near |= b.instances == k
                elif oa.vertex3d[:, 0].min() > 9.9:  # the far one: behind it
                    assert vb <= va, (index, k)
                    hidden_far += vb < va - 0.05
            # where the wall stands and no near vehicle is in front of it, the frame is the plate: the far vehicles
            # and their contact shadows behind it are hidden (camera effects are off)
            free = wall & ~near
            assert np.array_equal(b.image[free], plate[free]), index
            checked += np.count_nonzero(free & (a.instances > 0))  # pixels of far vehicles the wall hid
    assert hidden_far >= 3 and checked > 200  # and the test can fail: there were far vehicles behind the wall
