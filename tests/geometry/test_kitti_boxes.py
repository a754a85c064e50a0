"""KITTI / Rope3D boxes <-> the project's boxes: hand-worked angles and corner sets."""
import math

import numpy as np
import pytest

from centerloc3d.geometry import box_vertices
from centerloc3d.geometry.kitti_boxes import kitti_corners, kitti_to_world, observation_angle, world_to_kitti
from centerloc3d.geometry.road_frame import road_frame

P2 = np.array([[1000.0, 0, 640, 0], [0, 1000.0, 360, 0], [0, 0, 1, 0]])
LEVEL = road_frame([0, -1, 0, 1.65], P2)
TILT = 0.3
TILTED = road_frame([0.0, -math.cos(TILT), -math.sin(TILT), 6.5], P2)


def test_level_camera_hand_worked_box():
    # KITTI: a car 20 m ahead, 2 m to the right, heading along camera +x (ry = 0) -> world heading +x (yaw -pi/2)
    centre, dims, yaw = kitti_to_world(LEVEL, [[2.0, 1.65, 20.0]], [[1.5, 1.8, 4.2]], [0.0])
    assert np.allclose(centre, [[2.0, 20.0, 0.75]], atol=1e-12)
    assert np.allclose(dims, [[4.2, 1.8, 1.5]])
    assert yaw[0] == pytest.approx(-math.pi / 2)
    # ry = -pi/2 heads along camera +z: away from the camera along world +y (yaw 0)
    assert kitti_to_world(LEVEL, [[2.0, 1.65, 20.0]], [[1.5, 1.8, 4.2]], [-math.pi / 2])[2][0] == pytest.approx(0.0, abs=1e-12)


def test_tilted_camera_hand_worked_heading():
    # heading along the road away from the camera: camera (0, -sin t, cos t), Rx(t)^T of it is +z: ry = -pi/2
    loc, hwl, ry = world_to_kitti(TILTED, [[0.0, 30.0, 0.75]], [[4.0, 1.8, 1.5]], [0.0])
    assert ry[0] == pytest.approx(-math.pi / 2)
    assert np.allclose(hwl, [[1.5, 1.8, 4.0]])
    # bottom centre (0, 30, 0): camera coordinates R (B - C) with C = (0, 0, 6.5)
    b = np.array([0.0, 30.0, -6.5])
    expected = np.array([b[0], -math.sin(TILT) * b[1] - math.cos(TILT) * b[2], math.cos(TILT) * b[1] - math.sin(TILT) * b[2]])
    assert np.allclose(loc[0], expected, atol=1e-12)
    # heading toward world -x: camera -x, ry = pi
    assert abs(world_to_kitti(TILTED, [[0.0, 30.0, 0.75]], [[4.0, 1.8, 1.5]], [math.pi / 2])[2][0]) == pytest.approx(math.pi)


@pytest.mark.parametrize("frame", [LEVEL, TILTED], ids=["level", "tilted"])
def test_both_ways_agree_with_rope3d_corners(frame):
    rng = np.random.default_rng(3)
    n = 20
    centre = np.stack([rng.uniform(-10, 10, n), rng.uniform(8, 60, n), np.zeros(n)], 1)
    dims = np.stack([rng.uniform(3.5, 12, n), rng.uniform(1.6, 2.6, n), rng.uniform(1.3, 3.2, n)], 1)
    centre[:, 2] = dims[:, 2] / 2
    yaw = rng.uniform(-math.pi, math.pi, n)
    loc, hwl, ry = world_to_kitti(frame, centre, dims, yaw)
    corners_world = frame.to_world(kitti_corners(loc, hwl, ry, frame.up))
    official = box_vertices(centre, dims, yaw)
    for a, b in zip(corners_world, official):  # the same 8 points, in another order
        assert np.linalg.norm(a[:, None] - b[None], axis=-1).min(axis=1).max() < 1e-9
    c2, d2, y2 = kitti_to_world(frame, loc, hwl, ry)
    assert np.allclose(c2, centre, atol=1e-9) and np.allclose(d2, dims)
    assert np.allclose(np.angle(np.exp(1j * (y2 - yaw))), 0, atol=1e-12)


def test_observation_angle_is_ry_minus_the_ray_azimuth():
    assert observation_angle([[0.0, 1.6, 10.0]], [0.5])[0] == pytest.approx(0.5)
    assert observation_angle([[10.0, 1.6, 10.0]], [0.0])[0] == pytest.approx(-math.pi / 4)
    assert observation_angle([[-1.0, 1.6, 1.0]], [3.0])[0] == pytest.approx(3.0 + math.pi / 4 - 2 * math.pi)
