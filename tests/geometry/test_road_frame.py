"""The road-plane world frame of a camera over a ground plane, and the camera decomposition back."""
import math

import numpy as np
import pytest

from centerloc3d.geometry import CameraModel, project_points
from centerloc3d.geometry.road_frame import decompose_camera, ground_alignment, oriented_plane, road_frame

F, CX, CY, SIZE = 1200.0, 960.0, 540.0, (1920, 1080)
P2 = np.array([[F, 0, CX, 0], [0, F, CY, 0], [0, 0, 1, 0]], dtype=float)


def test_a_camera_tilted_down_over_its_plane_is_the_paper_camera_of_that_tilt_and_height():
    tilt, h = 0.3, 6.5
    # world up seen from a camera pitched down by `tilt`: (0, -cos, -sin); the plane is h below the camera
    plane = [0.0, -math.cos(tilt), -math.sin(tilt), h]
    frame = road_frame(plane, P2)
    assert frame.height == pytest.approx(h, abs=1e-12)
    assert np.allclose(frame.up, [0, -math.cos(tilt), -math.sin(tilt)], atol=1e-12)
    # y along the viewing direction projected on the road: (0, -sin, cos); x stays camera x
    assert np.allclose(frame.R[:, 1], [0, -math.sin(tilt), math.cos(tilt)], atol=1e-12)
    assert np.allclose(frame.R[:, 0], [1, 0, 0], atol=1e-12)
    cam = CameraModel.from_matrix(frame.world_matrix(P2), SIZE)
    expected = CameraModel(F, tilt, 0.0, h, SIZE)
    assert cam.has_parameters
    assert (cam.focal, cam.tilt, cam.pan, cam.height, cam.roll) == pytest.approx((F, tilt, 0.0, h, 0.0), abs=1e-9)
    pts = np.array([[2.0, 20.0, 0.0], [-5.0, 60.0, 1.5]])
    assert np.allclose(cam.project(pts), expected.project(pts), atol=1e-9)
    # the camera centre is (0, 0, h) and the frame maps it to the camera origin
    assert np.allclose(cam.center, [0, 0, h], atol=1e-9)
    assert np.allclose(frame.to_camera([0, 0, h]), 0, atol=1e-12)


def test_the_plane_may_be_written_with_either_sign_and_any_scale():
    a = road_frame([0.0, -0.95, -0.3, 7.0], P2)
    b = road_frame([0.0, 1.9, 0.6, -14.0], P2)
    assert np.allclose(a.R, b.R) and np.allclose(a.origin, b.origin) and a.height == pytest.approx(b.height)
    assert np.allclose(a.plane(), np.array([0.0, -0.95, -0.3, 7.0]) / math.hypot(0.95, 0.3))


def test_a_projection_centre_off_the_origin_puts_the_world_origin_under_it():
    P = P2.copy()
    P[:, 3] = [44.857, 0.2164, 0.002746]  # KITTI's P2: camera 2 beside the reference camera
    C = -np.linalg.solve(P[:, :3], P[:, 3])
    frame = road_frame([0, -1, 0, 1.65], P)
    assert frame.height == pytest.approx(1.65 - C[1], abs=1e-12)
    assert np.allclose(frame.origin, C + [0, frame.height, 0], atol=1e-12)
    cam = CameraModel.from_matrix(frame.world_matrix(P), SIZE)
    assert np.allclose(cam.center, [0, 0, frame.height], atol=1e-9)


def test_degenerate_planes_are_refused():
    with pytest.raises(ValueError, match="zero normal"):
        road_frame([0, 0, 0, 1], P2)
    with pytest.raises(ValueError, match="passes through the camera"):
        road_frame([0, -1, 0, 0], P2)
    with pytest.raises(ValueError, match="upside down"):
        road_frame([0, 1, 0, 1.5], P2)  # camera above a plane seen as its ceiling: up = +y (down the image)
    with pytest.raises(ValueError, match="looks along"):
        road_frame([0, -1e-12, -1, 5], P2)


def test_ground_alignment_is_the_rotation_about_x_for_a_pure_tilt():
    t = 0.3
    Rx = np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    assert np.allclose(ground_alignment([0, -math.cos(t), -math.sin(t)]), Rx, atol=1e-12)
    assert np.allclose(ground_alignment([0, -1, 0]), np.eye(3))
    G = ground_alignment([0.1, -0.9, -0.3])
    assert np.allclose(G @ [0, -1, 0], np.array([0.1, -0.9, -0.3]) / np.linalg.norm([0.1, -0.9, -0.3]))
    assert np.allclose(G @ G.T, np.eye(3)) and np.linalg.det(G) == pytest.approx(1.0)


def test_oriented_plane_measures_the_distance_to_the_point():
    n, d = oriented_plane([0, 2, 0, -4], [0, 0, 0])  # y = 2, origin above it in -y
    assert np.allclose(n, [0, -1, 0]) and d == pytest.approx(2.0)


@pytest.mark.parametrize("scale", [1.0, -3.5])
def test_decompose_camera_returns_the_paper_camera_parts_at_any_scale(scale):
    cam = CameraModel(1500.0, 0.25, 0.1, 7.0, SIZE, principal_point=(900.0, 500.0), roll=0.02)
    K, R, t = decompose_camera(scale * cam.P)
    assert np.allclose(K, cam.K, atol=1e-8)
    assert np.allclose(R, cam.R, atol=1e-12)
    assert np.allclose(-R.T @ t, [0, 0, 7.0], atol=1e-9)
    X = np.array([[1.0, 30.0, 0.5]])
    assert (R @ X[0] + t)[2] > 0  # visible points have camera z > 0
    assert np.allclose(project_points(np.hstack([K, np.zeros((3, 1))]), (X @ R.T + t)), cam.project(X), atol=1e-9)
