"""Boxes: the official SVLD-3D vertex order, yaw, base-point construction, 2D boxes, a real label."""
from __future__ import annotations

import math

import numpy as np
import pytest

from centerloc3d.geometry import (
    CameraModel,
    box_2d,
    box_from_base_point,
    box_vertices,
    boxes_from_vertices,
    perspective_from_center,
    perspective_sign,
    projected_center,
)

DIMS = (4.5, 1.8, 1.5)

# docs/architecture.md "One box and one vertex order", worked by hand for centre (+-5, 30, 0.75), l 4.5, w 1.8, h 1.5, yaw 0
RIGHT_EXPECTED = np.array([
    [4.1, 27.75, 0.0], [5.9, 27.75, 0.0], [5.9, 32.25, 0.0], [4.1, 32.25, 0.0],
    [4.1, 27.75, 1.5], [5.9, 27.75, 1.5], [5.9, 32.25, 1.5], [4.1, 32.25, 1.5],
])
LEFT_EXPECTED = np.array([
    [-4.1, 27.75, 0.0], [-5.9, 27.75, 0.0], [-5.9, 32.25, 0.0], [-4.1, 32.25, 0.0],
    [-4.1, 27.75, 1.5], [-5.9, 27.75, 1.5], [-5.9, 32.25, 1.5], [-4.1, 32.25, 1.5],
])


def test_box_vertices_right_perspective_official_order():
    np.testing.assert_allclose(box_vertices((5.0, 30.0, 0.75), DIMS, 0.0, "right"), RIGHT_EXPECTED, atol=1e-12)


def test_box_vertices_left_perspective_official_order():
    np.testing.assert_allclose(box_vertices((-5.0, 30.0, 0.75), DIMS, 0.0, "left"), LEFT_EXPECTED, atol=1e-12)


def test_box_vertices_left_perspective_on_right_side():
    # left order for a box at x = +5: v1 = (x_min, y_min), v0 = v1 + w x
    v = box_vertices((5.0, 30.0, 0.75), DIMS, 0.0, "left")
    np.testing.assert_allclose(v[1], [4.1, 27.75, 0.0], atol=1e-12)
    np.testing.assert_allclose(v[0], [5.9, 27.75, 0.0], atol=1e-12)
    np.testing.assert_allclose(v[2], [4.1, 32.25, 0.0], atol=1e-12)
    np.testing.assert_allclose(v[3], [5.9, 32.25, 0.0], atol=1e-12)


def test_perspective_rule_from_centre_sign():
    assert perspective_from_center([[5.0, 30.0, 0.75], [-5.0, 30.0, 0.75], [0.0, 10.0, 0.0]]).tolist() == ["right", "left", "right"]
    np.testing.assert_allclose(box_vertices((5.0, 30.0, 0.75), DIMS), RIGHT_EXPECTED, atol=1e-12)
    np.testing.assert_allclose(box_vertices((-5.0, 30.0, 0.75), DIMS), LEFT_EXPECTED, atol=1e-12)


def test_box_vertices_batched_with_mixed_perspectives():
    v = box_vertices([[5.0, 30.0, 0.75], [-5.0, 30.0, 0.75]], [DIMS, DIMS], [0.0, 0.0])
    assert v.shape == (2, 8, 3)
    np.testing.assert_allclose(v[0], RIGHT_EXPECTED, atol=1e-12)
    np.testing.assert_allclose(v[1], LEFT_EXPECTED, atol=1e-12)


def test_perspective_sign_forms():
    assert perspective_sign(["right", "left"]).tolist() == [1.0, -1.0]
    assert perspective_sign([True, False]).tolist() == [1.0, -1.0]
    with pytest.raises(ValueError, match="perspective"):
        perspective_sign(["up"])


def test_box_vertices_rejects_bad_dims():
    with pytest.raises(ValueError):
        box_vertices((5.0, 30.0, 0.75), (4.5, 0.0, 1.5))
    with pytest.raises(ValueError):
        box_vertices((5.0, 30.0, 0.75), (4.5, math.nan, 1.5))


def test_yaw_half_pi_heads_minus_x():
    v = box_vertices((5.0, 30.0, 0.75), DIMS, math.pi / 2, "right")
    along = v[2] - v[1]
    np.testing.assert_allclose(along, [-4.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(v.mean(0), [5.0, 30.0, 0.75], atol=1e-12)


def test_positive_yaw_turns_counter_clockwise():
    yaw = 0.3
    v = box_vertices((5.0, 30.0, 0.75), DIMS, yaw, "right")
    np.testing.assert_allclose(v[2] - v[1], [-4.5 * math.sin(yaw), 4.5 * math.cos(yaw), 0.0], atol=1e-12)
    # right perspective: v1 - v0 = w times the right-hand axis (cos yaw, sin yaw)
    np.testing.assert_allclose(v[1] - v[0], [1.8 * math.cos(yaw), 1.8 * math.sin(yaw), 0.0], atol=1e-12)
    np.testing.assert_allclose(v[4:] - v[:4], np.tile([0.0, 0.0, 1.5], (4, 1)), atol=1e-12)


def test_yaw_modulo_pi_is_the_same_box():
    a = box_vertices((5.0, 30.0, 0.75), DIMS, 0.4, "right")
    b = box_vertices((5.0, 30.0, 0.75), DIMS, 0.4 + math.pi, "right")
    np.testing.assert_allclose(a, b, atol=1e-12)


@pytest.mark.parametrize("yaw", [-math.pi / 2 + 1e-3, -1.0, -0.2, 0.0, 0.3, 1.2, math.pi / 2])
@pytest.mark.parametrize("perspective", ["left", "right"])
def test_boxes_from_vertices_round_trip(yaw, perspective):
    center = (3.0, 40.0, 0.8)
    dims = (4.2, 1.75, 1.6)
    box = boxes_from_vertices(box_vertices(center, dims, yaw, perspective))
    np.testing.assert_allclose(box, [*center, *dims, yaw], atol=1e-9)


def test_boxes_from_vertices_batched():
    verts = box_vertices([[3.0, 40.0, 0.8], [-2.0, 20.0, 1.0]], [[4.2, 1.75, 1.6], [10.0, 2.5, 2.0]], [0.2, -0.1])
    boxes = boxes_from_vertices(verts)
    np.testing.assert_allclose(boxes, [[3.0, 40.0, 0.8, 4.2, 1.75, 1.6, 0.2], [-2.0, 20.0, 1.0, 10.0, 2.5, 2.0, -0.1]], atol=1e-9)


# --------------------------------------------------------------------------- base point construction
@pytest.mark.parametrize("center, perspective", [((5.0, 30.0, 0.75), "right"), ((-5.0, 30.0, 0.75), "left"),
                                                 ((2.0, 60.0, 0.75), "left"), ((-3.0, 45.0, 0.75), "right")])
@pytest.mark.parametrize("yaw", [0.0, 0.15])
def test_box_from_base_point_reproduces_box_vertices(center, perspective, yaw, scene_camera):
    cam = scene_camera("A")
    expected = box_vertices(center, DIMS, yaw, perspective)
    base = cam.project(expected[1:2])[0]
    got = box_from_base_point(cam, base, DIMS, perspective, yaw)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    got_P = box_from_base_point(cam.P, base, DIMS, perspective, yaw)  # a bare 3x4 matrix works the same
    np.testing.assert_allclose(got_P, expected, atol=1e-9)


def test_box_from_base_point_batched_numpy(scene_camera):
    cam = scene_camera("C")
    expected = box_vertices([[5.0, 30.0, 0.75], [-5.0, 30.0, 0.75]], [DIMS, DIMS], 0.0)
    base = cam.project(expected[:, 1])
    got = box_from_base_point(cam, base, [DIMS, DIMS], ["right", "left"])
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_box_from_base_point_above_horizon_raises(scene_camera):
    cam = scene_camera("A")
    with pytest.raises(ValueError, match="horizon"):
        box_from_base_point(cam, np.array([960.0, -500.0]), DIMS, "right")


def test_box_from_base_point_accepts_plain_sequences(scene_camera):
    # documented as "(2,) or (N, 2) pixels": a tuple or list must take the NumPy path like box_vertices does
    cam = scene_camera("A")
    expected = box_vertices((5.0, 30.0, 0.75), DIMS, 0.0, "right")
    base = tuple(cam.project(expected[1:2])[0])
    np.testing.assert_allclose(box_from_base_point(cam, base, DIMS, "right"), expected, atol=1e-9)
    np.testing.assert_allclose(box_from_base_point(cam, [list(base)], [DIMS], ["right"])[0], expected, atol=1e-9)


def _torch_inputs(torch, scene_camera):
    cams = [scene_camera("A"), scene_camera("C")]
    centers = np.array([[5.0, 30.0, 0.75], [-5.0, 30.0, 0.75]])
    expected = box_vertices(centers, [DIMS, DIMS], 0.0, ["right", "left"])
    base = np.stack([c.project(e[1:2])[0] for c, e in zip(cams, expected)])
    P = torch.tensor(np.stack([c.P for c in cams]), dtype=torch.float64)
    base_t = torch.tensor(base, dtype=torch.float64, requires_grad=True)
    dims_t = torch.tensor([DIMS, DIMS], dtype=torch.float64, requires_grad=True)
    sign = torch.tensor([1.0, -1.0], dtype=torch.float64)
    return P, base_t, dims_t, sign, expected


def test_box_from_base_point_torch_matches_numpy(scene_camera):
    torch = pytest.importorskip("torch")
    P, base_t, dims_t, sign, expected = _torch_inputs(torch, scene_camera)
    out = box_from_base_point(P, base_t, dims_t, sign)
    assert out.shape == (2, 8, 3)
    np.testing.assert_allclose(out.detach().numpy(), expected, atol=1e-9)


def test_box_from_base_point_torch_gradients_reach_dims_and_base_point(scene_camera):
    torch = pytest.importorskip("torch")
    P, base_t, dims_t, sign, _ = _torch_inputs(torch, scene_camera)
    out = box_from_base_point(P, base_t, dims_t, sign)
    out.sum().backward()
    assert base_t.grad is not None and torch.all(torch.isfinite(base_t.grad)) and base_t.grad.abs().sum() > 0
    assert dims_t.grad is not None and torch.all(dims_t.grad.abs().sum(0) > 0)  # l, w and h all matter
    # sum of all coordinates grows by 4 per metre of height (top z), each vertex x/y shift is linear in l and w
    assert dims_t.grad[:, 2].tolist() == pytest.approx([4.0, 4.0])


def test_box_from_base_point_torch_gradcheck(scene_camera):
    torch = pytest.importorskip("torch")
    P, base_t, dims_t, sign, _ = _torch_inputs(torch, scene_camera)
    assert torch.autograd.gradcheck(lambda b, d: box_from_base_point(P, b, d, sign), (base_t, dims_t))


# --------------------------------------------------------------------------- 2D boxes
V2D = np.array([[10, 20], [30, 25], [28, 40], [12, 38], [11, 5], [31, 8], [29, 22], [13, 21]], dtype=float)


def test_box_2d_hand_values():
    np.testing.assert_allclose(box_2d(V2D), [10.0, 5.0, 21.0, 35.0])


def test_box_2d_clipped_to_image():
    np.testing.assert_allclose(box_2d(V2D, image_size=(30, 30)), [10.0, 5.0, 19.0, 24.0])


def test_box_2d_batched():
    out = box_2d(np.stack([V2D, V2D + 100.0]))
    np.testing.assert_allclose(out, [[10.0, 5.0, 21.0, 35.0], [110.0, 105.0, 21.0, 35.0]])


# --------------------------------------------------------------------------- veh_loc_2d: the projected box centre
P_HAND = np.array([[100.0, 50.0, 0.0, 0.0], [0.0, 40.0, -100.0, 0.0], [0.0, 1.0, 0.0, 0.0]])  # u = 100x/y + 50, v = 40 - 100z/y


def test_projected_center_hand_values():
    # centre (5, 30, 0.75): u = 500/30 + 50, v = 40 - 75/30
    np.testing.assert_allclose(projected_center(P_HAND, RIGHT_EXPECTED), [50.0 + 50.0 / 3.0, 37.5], atol=1e-12)


def test_projected_center_batched_camera_and_per_box_matrices(scene_camera):
    cam_a, cam_c = scene_camera("A"), scene_camera("C")
    centers = np.array([(5.3, 41.7, 0.73), (-3.9, 60.2, 1.42), (2.0, 25.0, 1.2)])
    dims = np.array([(4.41, 1.79, 1.46), (11.3, 2.7, 2.84), (6.0, 2.2, 2.4)])
    v3 = box_vertices(centers, dims, np.array([0.0, 0.3, -1.1]))
    out = projected_center(cam_a, v3)
    assert out.shape == (3, 2)
    np.testing.assert_allclose(out, cam_a.project(centers), atol=1e-9)
    np.testing.assert_allclose(projected_center(cam_a.P, v3[1]), out[1], atol=1e-12)  # (8, 3) -> (2,)
    # back-projecting it at half the height returns the box centre (the official scripts' use of veh_loc_2d)
    np.testing.assert_allclose(cam_a.backproject(out, dims[:, 2] / 2), centers, atol=1e-9)
    P = np.stack([cam_a.P, cam_c.P, cam_a.P])
    np.testing.assert_allclose(projected_center(P, v3), [out[0], cam_c.project(centers[1:2])[0], out[2]], atol=1e-9)
    # not the mean of the projected vertices: the bus 60 m away already differs by more than a pixel
    assert np.linalg.norm(cam_a.project(v3[1]).mean(0) - out[1]) > 1.0


def test_projected_center_rejects_other_shapes():
    with pytest.raises(ValueError, match="vertices"):
        projected_center(P_HAND, V2D)


# --------------------------------------------------------------------------- the real reference label
@pytest.fixture(scope="module")
def reference_label(svld3d_dir):
    from centerloc3d.io import read_annotation, read_calibration

    ann = read_annotation(svld3d_dir / "Annotations" / "session0_center_000000.xml")
    cam = read_calibration(svld3d_dir / "Calib" / "session0_centre_calibParams.xml", ann.size[:2])
    return ann.objects[0], cam


def test_reference_label_box_from_base_point_reprojects(reference_label):
    obj, cam = reference_label
    verts = box_from_base_point(cam, obj.base_point, obj.dims, obj.perspective)
    err = np.linalg.norm(cam.project(verts) - obj.vertex2d, axis=1)
    assert err.max() < 3.0


def test_reference_label_vertex3d_reprojects(reference_label):
    obj, cam = reference_label
    err = np.linalg.norm(cam.project(obj.vertex3d) - obj.vertex2d, axis=1)
    assert err.max() < 1.5


def test_reference_label_order_and_perspective(reference_label):
    obj, _ = reference_label
    box = boxes_from_vertices(obj.vertex3d)
    np.testing.assert_allclose(box[3:6], obj.dims, atol=1e-3)  # official order: v1-v0 = width, v2-v1 = length
    assert abs(box[6]) < 0.02  # nearly axis-aligned (veh_angle 180)
    assert perspective_from_center(box[:3]) == obj.perspective


def test_reference_label_veh_loc_2d_is_the_projected_box_centre(reference_label):
    # LabelImg-3D writes veh_loc_2d as the projection of the 3D box centre, rounded to whole pixels
    obj, cam = reference_label
    assert np.linalg.norm(projected_center(cam, obj.vertex3d) - obj.centroid2d) < 1.2


def test_scale_boxes_keeps_the_centroid_or_the_bottom_numpy_and_torch_alike():
    import torch

    from centerloc3d.geometry import CameraModel, scale_boxes

    cam = CameraModel(2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080))
    centre = np.array([[12.0, 40.0, 0.7], [20.0, 110.0, 0.65]])
    dims = np.array([[4.0, 1.6, 1.4], [3.6, 1.5, 1.3]])
    factors = np.array([[1.0, 1.1, 1.2], [0.9, 1.0, 1.1]])
    uv = cam.project(centre)
    c, d, uv2, depth = scale_boxes(cam.P, uv, centre, dims, factors, "centroid")
    np.testing.assert_allclose(d, dims * factors)
    np.testing.assert_allclose(c[:, 2], d[:, 2] / 2)
    np.testing.assert_allclose(cam.project(c), uv, atol=1e-9)  # the same image point, at the new half height
    assert np.all(depth > 0) and np.all(np.hypot(*c[:, :2].T) < np.hypot(*centre[:, :2].T))  # taller: nearer
    b, _, uvb, _ = scale_boxes(cam.P, uv, centre, dims, factors, "bottom")
    np.testing.assert_allclose(b[:, :2], centre[:, :2])
    np.testing.assert_allclose(b[:, 2], d[:, 2] / 2)
    np.testing.assert_allclose(uvb, cam.project(b), atol=1e-9)
    for anchor in ("centroid", "bottom"):
        t = scale_boxes(torch.tensor(cam.P), torch.tensor(uv), torch.tensor(centre), torch.tensor(dims),
                        torch.tensor(factors), anchor)
        n = scale_boxes(cam.P, uv, centre, dims, factors, anchor)
        for a, e in zip(t, n):
            np.testing.assert_allclose(a.numpy(), e, rtol=1e-12, atol=1e-9)
    with pytest.raises(ValueError, match="anchor must be one of bottom, centroid"):
        scale_boxes(cam.P, uv, centre, dims, factors, "top")
