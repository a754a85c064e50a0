"""Procedural vehicle meshes (vehicle_meshes.builders): inside the label box, touching it, small, dispatchable."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from centerloc3d.geometry import box_vertices
from vehicle_meshes import SIZE_PRIORS, VEHICLE_TYPES, box_parts, parts_bounds, pose_matrix, sample_dims, shaped_parts, vehicle_parts

TOUCH_TOL = 0.02  # m


def _box_limits(dims):
    l, w, h = dims
    return np.array([-w / 2, -l / 2, 0.0]), np.array([w / 2, l / 2, h])


def _dims_cases(vehicle_type, n=40, seed=0):
    rng = np.random.default_rng(seed)
    priors = SIZE_PRIORS[vehicle_type]
    cases = [sample_dims(vehicle_type, rng) for _ in range(n)]
    cases.append(np.array([p.low for p in priors]))
    cases.append(np.array([p.high for p in priors]))
    cases.append(np.array([priors[0].low, priors[1].high, priors[2].high]))  # short, wide, tall
    cases.append(np.array([priors[0].high, priors[1].low, priors[2].low]))  # long, narrow, low
    return cases


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_shaped_parts_lie_inside_the_box(vehicle_type):
    rng = np.random.default_rng(1)
    for dims in _dims_cases(vehicle_type):
        lo, hi = _box_limits(dims)
        for part in shaped_parts(vehicle_type, dims, rng):
            v = part.mesh.vertices
            assert np.all(v >= lo - 1e-6) and np.all(v <= hi + 1e-6), (vehicle_type, dims, part.name)


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_shaped_parts_touch_all_six_faces(vehicle_type):
    rng = np.random.default_rng(2)
    for dims in _dims_cases(vehicle_type, seed=5):
        lo, hi = _box_limits(dims)
        bounds = parts_bounds(shaped_parts(vehicle_type, dims, rng))
        assert np.all(np.abs(bounds[0] - lo) <= TOUCH_TOL) and np.all(np.abs(bounds[1] - hi) <= TOUCH_TOL), (vehicle_type, dims, bounds)


def test_shaped_parts_touch_the_odd_sizes_too():
    rng = np.random.default_rng(3)
    for vehicle_type, dims in [("Car", [2.5, 1.4, 1.0]), ("Truck", [30.0, 2.6, 4.5]), ("Bus", [6.0, 2.2, 2.0])]:
        lo, hi = _box_limits(dims)
        bounds = parts_bounds(shaped_parts(vehicle_type, dims, rng))
        assert np.all(bounds[0] >= lo - 1e-6) and np.all(bounds[1] <= hi + 1e-6)
        assert np.all(np.abs(bounds - np.stack([lo, hi])) <= TOUCH_TOL)


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_shaped_parts_are_small_closed_meshes(vehicle_type):
    rng = np.random.default_rng(4)
    for dims in _dims_cases(vehicle_type, n=5):
        parts = shaped_parts(vehicle_type, dims, rng)
        assert sum(len(p.mesh.faces) for p in parts) < 2000
        for p in parts:
            assert p.mesh.is_watertight and p.mesh.volume > 0, p.name


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_wheels_stand_on_the_road_with_axis_along_x(vehicle_type):
    dims = np.array([p.mean for p in SIZE_PRIORS[vehicle_type]])
    wheels = [p for p in shaped_parts(vehicle_type, dims, np.random.default_rng(0)) if p.name.startswith("wheel")]
    assert len(wheels) >= 4
    for wheel in wheels:
        (x0, y0, z0), (x1, y1, z1) = wheel.mesh.bounds
        radius = (z1 - z0) / 2
        assert abs(z0) < 1e-9 and 0.25 <= radius <= 0.5
        assert abs((y1 - y0) / 2 - radius) < 1e-6 and (x1 - x0) < radius
    assert {w.mesh.bounds[:, 0].mean() > 0 for w in wheels} == {True, False}


@pytest.mark.parametrize("vehicle_type", VEHICLE_TYPES)
def test_shaped_parts_have_the_named_pieces(vehicle_type):
    parts = shaped_parts(vehicle_type, sample_dims(vehicle_type, np.random.default_rng(0)), np.random.default_rng(0))
    names = [p.name for p in parts]
    assert any(n.startswith("window") for n in names)
    assert any(n.startswith("headlight") for n in names) and any(n.startswith("taillight") for n in names)
    expected = {"Car": {"body", "cabin", "bonnet"}, "Truck": {"cab", "cargo", "bonnet"}, "Bus": {"body"}}[vehicle_type]
    assert expected <= set(names)
    for p in parts:
        assert len(p.color) == 4 and all(0.0 <= c <= 1.0 for c in p.color)
        assert 0.0 <= p.metallic <= 1.0 and 0.0 <= p.roughness <= 1.0
        if p.name.startswith("window"):
            assert max(p.color[:3]) < 0.2


def test_car_cabin_is_tapered_and_shorter_than_body():
    parts = {p.name: p for p in shaped_parts("Car", [4.4, 1.8, 1.47], np.random.default_rng(0))}
    cabin, body = parts["cabin"].mesh, parts["body"].mesh
    cab_len = np.ptp(cabin.vertices[:, 1])
    top = cabin.vertices[np.isclose(cabin.vertices[:, 2], 1.47)]
    assert cab_len < 0.7 * np.ptp(body.vertices[:, 1])
    assert np.ptp(top[:, 1]) < cab_len and np.ptp(top[:, 0]) < np.ptp(cabin.vertices[:, 0])


def test_box_parts_are_exactly_the_label_box():
    dims = np.array([4.5, 1.8, 1.5])
    parts = box_parts(dims, np.random.default_rng(0))
    assert len(parts) == 1 and len(parts[0].mesh.faces) == 12
    np.testing.assert_allclose(parts[0].mesh.bounds, np.stack(_box_limits(dims)), atol=1e-12)
    assert parts[0].mesh.volume == pytest.approx(np.prod(dims))


def test_body_colours_are_mostly_achromatic_and_deterministic():
    colours = np.array([box_parts([4, 2, 1.5], np.random.default_rng(s))[0].color[:3] for s in range(400)])
    saturation = colours.max(1) - colours.min(1)
    assert 0.5 < np.mean(saturation < 0.1) < 0.95
    a = box_parts([4, 2, 1.5], np.random.default_rng(9))[0].color
    assert a == box_parts([4, 2, 1.5], np.random.default_rng(9))[0].color


def test_vehicle_parts_dispatches_and_validates():
    rng = np.random.default_rng(0)
    assert len(vehicle_parts("Car", [4.4, 1.8, 1.5], "box", rng)) == 1
    assert len(vehicle_parts("Bus", [12, 2.6, 2.9], "shaped", rng)) > 5
    with pytest.raises(ValueError, match="style"):
        vehicle_parts("Car", [4.4, 1.8, 1.5], "fancy", rng)
    with pytest.raises(ValueError, match="vehicle type"):
        vehicle_parts("Tank", [4.4, 1.8, 1.5], "box", rng)
    with pytest.raises(ValueError, match="dims"):
        vehicle_parts("Car", [4.4, -1.8, 1.5], "shaped", rng)


@pytest.mark.parametrize("yaw", [0.0, 0.3, np.pi, np.pi - 0.2])
def test_pose_matrix_maps_the_box_onto_box_vertices(yaw):
    center, dims = np.array([3.0, 40.0, 0.75]), np.array([4.2, 1.8, 1.5])
    mesh = box_parts(dims, np.random.default_rng(0))[0].mesh.copy()
    mesh.apply_transform(pose_matrix(center, dims, yaw))
    expected = box_vertices(center, dims, yaw)
    dist = np.linalg.norm(mesh.vertices[:, None] - expected[None], axis=-1)
    assert np.all(dist.min(1) < 1e-9) and np.all(dist.min(0) < 1e-9)


def test_pose_matrix_front_points_along_heading():
    dims = np.array([4.0, 1.8, 1.5])
    T = pose_matrix([0, 0, 0.75], dims, np.pi / 2)  # yaw +90 deg: heading -x
    front = T @ np.array([0.0, 2.0, 0.0, 1.0])
    np.testing.assert_allclose(front[:3], [-2.0, 0.0, 0.0], atol=1e-12)


def test_vehicle_meshes_does_not_import_pyrender():
    code = "import sys, vehicle_meshes; assert 'pyrender' not in sys.modules and 'OpenGL' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[2])
