"""CameraModel: the paper's P = K R T, projection round trips, validation, matrices, vanishing points."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from centerloc3d.geometry import CameraModel, backproject_points, project_points

PAPER_A = (2878.13, 0.17874, 0.26604, 10.11908)  # scene A: f, tilt, pan, h


# --------------------------------------------------------------------------- independent reference formulas
def hand_R(tilt, pan):
    """The paper's explicit R matrix (docs/architecture.md "One camera model"), entry by entry."""
    cf, sf, ct, st_ = math.cos(tilt), math.sin(tilt), math.cos(pan), math.sin(pan)
    return np.array([
        [ct, -st_, 0.0],
        [-sf * st_, -sf * ct, -cf],
        [cf * st_, cf * ct, -sf],
    ])


def hand_P(f, tilt, pan, h, cx, cy):
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    T = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -h]])
    return K @ hand_R(tilt, pan) @ T


def ray_to_plane(f, tilt, pan, h, cx, cy, uv, z):
    """World point seen at pixel ``uv`` on the plane at height ``z``: C + t R^T K^-1 (u, v, 1), t > 0."""
    R = hand_R(tilt, pan)
    d = R.T @ np.array([(uv[0] - cx) / f, (uv[1] - cy) / f, 1.0])
    t = (z - h) / d[2]
    assert t > 0
    return np.array([0.0, 0.0, h]) + t * d


def brno_calibration(vp1, vp2, pp):
    """BrnoCompSpeed's computeCameraCalibration (transcribed): focal and road plane ``[n, 10]``, ``n_z > 0``."""
    vp1, vp2, pp = (np.asarray(a, dtype=np.float64) for a in (vp1, vp2, pp))
    f = math.sqrt(-np.dot(vp1 - pp, vp2 - pp))
    ppW = np.array([pp[0], pp[1], 0.0])
    vp3W = np.cross(np.array([vp1[0], vp1[1], f]) - ppW, np.array([vp2[0], vp2[1], f]) - ppW)
    vp3 = vp3W[:2] / vp3W[2] * f + ppW[:2]
    vp3_direction = np.array([vp3[0], vp3[1], f]) - ppW
    return f, np.append(vp3_direction / np.linalg.norm(vp3_direction), 10.0)


def brno_world_on_road(p, f, road_plane, pp):
    """BrnoCompSpeed's getWorldCoordinagesOnRoadPlane (transcribed): camera at ppW = (pp, 0), ray (p - pp, f)."""
    ppW = np.array([pp[0], pp[1], 0.0])
    direction = np.array([p[0], p[1], f]) - ppW
    t = -np.dot(road_plane, np.append(ppW, 1.0)) / np.dot(road_plane[:3], direction)
    return ppW + t * direction


def brno_distance(vp1, vp2, pp, scale, p1, p2):
    f, plane = brno_calibration(vp1, vp2, pp)
    w1, w2 = brno_world_on_road(p1, f, plane, pp), brno_world_on_road(p2, f, plane, pp)
    return scale * np.linalg.norm(w1 - w2)


def brno_camera_height(vp1, vp2, pp, scale):
    """Distance (m) from BrnoCompSpeed's camera centre (pp, 0) to its road plane n.X + 10 = 0."""
    _, plane = brno_calibration(vp1, vp2, pp)
    return scale * abs(np.dot(plane, [pp[0], pp[1], 0.0, 1.0]))


# --------------------------------------------------------------------------- P = K R T
@pytest.mark.parametrize("name", ["A", "B", "C", "D", "E"])
def test_P_is_K_R_T_of_design(name, paper_scenes):
    f, tilt, pan, h, size = paper_scenes[name]
    cam = CameraModel(f, tilt, pan, h, size)
    expected = hand_P(f, tilt, pan, h, size[0] / 2, size[1] / 2)
    np.testing.assert_allclose(cam.P, expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(cam.R, hand_R(tilt, pan), atol=1e-15)
    np.testing.assert_allclose(cam.center, [0.0, 0.0, h], atol=1e-9)


def test_P_with_explicit_principal_point():
    cam = CameraModel(2000.0, 0.2, -0.1, 9.0, (1920, 1080), principal_point=(900.5, 500.25))
    np.testing.assert_allclose(cam.P, hand_P(2000.0, 0.2, -0.1, 9.0, 900.5, 500.25), rtol=1e-12, atol=1e-9)


def test_camera_foot_projects_below_centre_and_road_goes_up():
    # pan 0: the point below the camera's line of sight is on the central column; far road points rise to the horizon
    cam = CameraModel(2000.0, 0.2, 0.0, 10.0, (1920, 1080))
    uv = cam.project([[0.0, 10.0 / math.tan(0.2), 0.0], [0.0, 1e10, 0.0]])
    np.testing.assert_allclose(uv[0], [960.0, 540.0], atol=1e-9)  # the optical axis hits the road there
    np.testing.assert_allclose(uv[1], [960.0, 540.0 - 2000.0 * math.tan(0.2)], atol=1e-3)


# --------------------------------------------------------------------------- round trips (hypothesis)
camera_params = st.tuples(
    st.floats(1000.0, 4000.0),
    st.floats(0.1, 0.35),
    st.one_of(st.just(0.0), st.floats(-0.4, 0.4)),
    st.floats(7.0, 11.0),
)
pixel_fracs = st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 3.0)), min_size=1, max_size=6)


def _pixels_in_view(f, tilt, size, fracs, margin=30.0):
    """Pixels inside the image and at least ``margin`` px below the horizon v = cy - f tan(tilt)."""
    w, h = size
    v_min = max(0.0, h / 2 - f * math.tan(tilt) + margin)
    uv = np.array([[fu * (w - 1), v_min + fv * (h - 1 - v_min)] for fu, fv, _ in fracs])
    z = np.array([fz for _, _, fz in fracs])
    return uv, z


@settings(max_examples=150, deadline=None)
@given(camera_params, pixel_fracs)
def test_backproject_then_project_round_trip(params, fracs):
    f, tilt, pan, h = params
    size = (1920, 1080)
    cam = CameraModel(f, tilt, pan, h, size)
    uv, z = _pixels_in_view(f, tilt, size, fracs)
    world = cam.backproject(uv, z)
    expected = np.array([ray_to_plane(f, tilt, pan, h, 960.0, 540.0, p, zz) for p, zz in zip(uv, z)])
    np.testing.assert_allclose(world, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(cam.project(world), uv, atol=1e-6)


@settings(max_examples=150, deadline=None)
@given(camera_params, pixel_fracs)
def test_project_then_backproject_round_trip(params, fracs):
    f, tilt, pan, h = params
    size = (1920, 1080)
    cam = CameraModel(f, tilt, pan, h, size)
    uv, z = _pixels_in_view(f, tilt, size, fracs)
    world = np.array([ray_to_plane(f, tilt, pan, h, 960.0, 540.0, p, zz) for p, zz in zip(uv, z)])
    pix = cam.project(world)
    np.testing.assert_allclose(pix, uv, atol=1e-6)
    np.testing.assert_allclose(cam.backproject(pix, world[:, 2]), world, rtol=1e-9, atol=1e-9)


def test_backproject_z_scalar_and_array(scene_camera):
    cam = scene_camera("A")
    uv = np.array([[900.0, 700.0], [1200.0, 900.0], [300.0, 1000.0]])
    z = np.array([0.0, 1.5, 3.0])
    per_point = cam.backproject(uv, z)
    assert per_point.shape == (3, 3)
    np.testing.assert_allclose(per_point[:, 2], z)
    for i in range(3):
        alone = cam.backproject(uv[i:i + 1], float(z[i]))
        np.testing.assert_allclose(per_point[i], alone[0], rtol=1e-12)
        np.testing.assert_allclose(alone[0], ray_to_plane(*PAPER_A, 960.0, 540.0, uv[i], z[i]), rtol=1e-9)
    at_scalar = cam.backproject(uv, 1.5)
    np.testing.assert_allclose(at_scalar[:, 2], 1.5)
    np.testing.assert_allclose(at_scalar[1], per_point[1], rtol=1e-12)


def test_backproject_single_pixel_shape(scene_camera):
    world = scene_camera("A").backproject([960.0, 800.0], 0.0)
    assert world.shape == (1, 3)


# --------------------------------------------------------------------------- vanishing point
@pytest.mark.parametrize("name", ["A", "B", "C", "D", "E"])
def test_road_vanishing_point_formula(name, paper_scenes):
    f, tilt, pan, h, size = paper_scenes[name]
    cam = CameraModel(f, tilt, pan, h, size)
    expected = np.array([-f * math.tan(pan) / math.cos(tilt), -f * math.tan(tilt)])
    np.testing.assert_allclose(cam.vanishing_point() - cam.principal_point, expected, rtol=1e-12, atol=1e-9)
    # the image of a very far road point converges to it
    far = cam.project([[3.0, 1e8, 0.0]])[0]
    np.testing.assert_allclose(far - cam.principal_point, expected, atol=1e-3)


def test_vanishing_point_pan_zero_is_on_central_column():
    cam = CameraModel(2500.0, 0.15, 0.0, 9.0, (1920, 1080))
    np.testing.assert_allclose(cam.vanishing_point(), [960.0, 540.0 - 2500.0 * math.tan(0.15)], atol=1e-9)


# --------------------------------------------------------------------------- numpy / torch twin
def _cameras_and_points():
    rng = np.random.default_rng(0)
    cams = [CameraModel(f, t, p, h, (1920, 1080)) for f, t, p, h in
            [(2878.13, 0.17874, 0.26604, 10.11908), (1200.0, 0.33, 0.0, 7.5), (3900.0, 0.12, -0.38, 10.5), (2000.0, 0.25, 0.1, 8.0)]]
    uv = np.stack([np.column_stack([rng.uniform(0, 1919, 5), rng.uniform(700, 1079, 5)]) for _ in cams])
    z = rng.uniform(0.0, 3.0, (len(cams), 5))
    pts = np.stack([cam.backproject(u, zz) for cam, u, zz in zip(cams, uv, z)])
    return cams, uv, z, pts


def test_torch_project_points_batched_matches_numpy():
    torch = pytest.importorskip("torch")
    cams, uv, z, pts = _cameras_and_points()
    P = torch.tensor(np.stack([c.P for c in cams]), dtype=torch.float64)
    out = project_points(P, torch.tensor(pts, dtype=torch.float64))
    assert out.shape == (4, 5, 2) and out.dtype == torch.float64
    expected = np.stack([c.project(p) for c, p in zip(cams, pts)])
    np.testing.assert_allclose(out.numpy(), expected, rtol=0, atol=1e-9)


def test_torch_backproject_points_batched_matches_numpy():
    torch = pytest.importorskip("torch")
    cams, uv, z, pts = _cameras_and_points()
    P = torch.tensor(np.stack([c.P for c in cams]), dtype=torch.float64)
    out = backproject_points(P, torch.tensor(uv), torch.tensor(z))
    expected = np.stack([c.backproject(u, zz) for c, u, zz in zip(cams, uv, z)])
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-12, atol=1e-9)
    scalar_z = backproject_points(P, torch.tensor(uv), 1.0)
    expected1 = np.stack([c.backproject(u, 1.0) for c, u in zip(cams, uv)])
    np.testing.assert_allclose(scalar_z.numpy(), expected1, rtol=1e-12, atol=1e-9)


def _normalised(cams, uv):
    """Matrices K^-1 P and pixels K^-1 uv: the same geometry with O(1) entries, so finite differences are well conditioned."""
    P = np.stack([np.linalg.inv(c.K) @ c.P for c in cams])
    uvn = np.stack([(u - c.principal_point) / c.focal for c, u in zip(cams, uv)])
    return P, uvn


def test_torch_backproject_gradcheck_uv_and_P():
    torch = pytest.importorskip("torch")
    cams, uv, z, pts = _cameras_and_points()
    P, uvn = _normalised(cams[:2], uv[:2, :3])
    P_t = torch.tensor(P, dtype=torch.float64, requires_grad=True)
    uv_t = torch.tensor(uvn, dtype=torch.float64, requires_grad=True)
    z_t = torch.tensor(z[:2, :3], dtype=torch.float64)
    out = backproject_points(P_t, uv_t, z_t)
    np.testing.assert_allclose(out.detach().numpy(), pts[:2, :3], rtol=1e-9, atol=1e-9)  # same geometry
    assert torch.autograd.gradcheck(lambda P_, uv_: backproject_points(P_, uv_, z_t)[..., :2], (P_t, uv_t))
    out[..., :2].sum().backward()
    assert P_t.grad is not None and torch.all(torch.isfinite(P_t.grad)) and P_t.grad.abs().sum() > 0
    assert uv_t.grad is not None and uv_t.grad.abs().sum() > 0


def test_torch_project_gradcheck():
    torch = pytest.importorskip("torch")
    cams, uv, _, pts = _cameras_and_points()
    P, _ = _normalised(cams[:2], uv[:2])
    P_t = torch.tensor(P, requires_grad=True)
    pts_t = torch.tensor(pts[:2, :3], requires_grad=True)
    assert torch.autograd.gradcheck(project_points, (P_t, pts_t))


# --------------------------------------------------------------------------- validation
GOOD = dict(focal=2000.0, tilt=0.2, pan=0.1, height=9.0, image_size=(1920, 1080))


@pytest.mark.parametrize("field, value", [
    ("focal", 0.0), ("focal", -100.0),
    ("height", 0.0), ("height", -1.0),
    ("tilt", math.pi / 2), ("tilt", -math.pi / 2), ("tilt", 2.0),
])
def test_invalid_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        CameraModel(**dict(GOOD, **{field: value}))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field", ["focal", "tilt", "pan", "height", "roll"])
def test_non_finite_parameter_raises_naming_the_field(field, bad):
    with pytest.raises(ValueError, match=field):
        CameraModel(**dict(GOOD, **{field: bad}))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_principal_point_raises(bad):
    with pytest.raises(ValueError, match="principal_point"):
        CameraModel(**GOOD, principal_point=(bad, 540.0))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_image_size_raises(bad):
    with pytest.raises(ValueError, match="image_size"):
        CameraModel(**dict(GOOD, image_size=(bad, 1080)))


def test_non_finite_points_raise(scene_camera):
    cam = scene_camera("A")
    with pytest.raises(ValueError, match="points"):
        cam.project([[0.0, math.nan, 0.0]])
    with pytest.raises(ValueError, match="uv"):
        cam.backproject([[math.inf, 600.0]])


def test_backproject_above_horizon_raises(scene_camera):
    cam = scene_camera("A")
    f, tilt = PAPER_A[0], PAPER_A[1]
    v_horizon = 540.0 - f * math.tan(tilt)
    with pytest.raises(ValueError, match="horizon"):
        cam.backproject([[960.0, v_horizon - 50.0]], 0.0)


def test_backproject_above_horizon_mask(scene_camera):
    cam = scene_camera("A")
    v_horizon = 540.0 - PAPER_A[0] * math.tan(PAPER_A[1])
    world, mask = cam.backproject([[960.0, 800.0], [960.0, v_horizon - 50.0], [100.0, v_horizon - 1.0]], 0.0, return_mask=True)
    assert mask.tolist() == [True, False, False]
    assert np.all(np.isfinite(world[0]))
    assert np.all(np.isnan(world[1:]))


def test_project_behind_camera_raises(scene_camera):
    with pytest.raises(ValueError, match="behind"):
        scene_camera("A").project([[0.0, -50.0, 0.0]])


# --------------------------------------------------------------------------- from_matrix
@pytest.mark.parametrize("kwargs", [
    dict(focal=2878.13, tilt=0.17874, pan=0.26604, height=10.11908),
    dict(focal=1142.26, tilt=0.33372, pan=0.0, height=7.16644),
    dict(focal=3384.25, tilt=0.26295, pan=-0.24869, height=8.12649, roll=0.05),
    dict(focal=2000.0, tilt=0.2, pan=0.3, height=9.0, principal_point=(950.0, 530.0)),
])
@pytest.mark.parametrize("scale", [1.0, 3.7e-3, -2.0])
def test_from_matrix_recovers_parameters(kwargs, scale):
    cam = CameraModel(image_size=(1920, 1080), **kwargs)
    back = CameraModel.from_matrix(scale * cam.P, (1920, 1080))
    assert back.has_parameters
    assert back.focal == pytest.approx(cam.focal, rel=1e-6)
    assert back.height == pytest.approx(cam.height, rel=1e-6)
    assert back.tilt == pytest.approx(cam.tilt, abs=1e-6)
    assert back.pan == pytest.approx(cam.pan, abs=1e-6)
    assert back.roll == pytest.approx(cam.roll, abs=1e-6)
    np.testing.assert_allclose(back.principal_point, cam.principal_point, atol=1e-6 * cam.focal)


@pytest.mark.parametrize("A", [
    np.array([[1.1, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # fx != fy
    np.array([[1.0, 0.05, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # skew
])
def test_from_matrix_general_matrix(A, scene_camera):
    cam = scene_camera("A")
    general = CameraModel.from_matrix(A @ cam.P, (1920, 1080))
    assert general.focal is None and general.tilt is None and general.pan is None and general.height is None
    assert not general.has_parameters
    world = cam.backproject([[900.0, 700.0], [1500.0, 1000.0], [200.0, 600.0]], [0.0, 1.0, 2.5])
    uv = cam.project(world)
    expected = (np.column_stack([uv, np.ones(3)]) @ A.T)[:, :2]  # pixel mapped by A (A has last row 0 0 1)
    np.testing.assert_allclose(general.project(world), expected, atol=1e-8)
    np.testing.assert_allclose(general.backproject(expected, world[:, 2]), world, rtol=1e-9, atol=1e-9)


def test_from_matrix_rejects_bad_matrices():
    with pytest.raises(ValueError, match="3x4"):
        CameraModel.from_matrix(np.eye(3), (1920, 1080))
    P = CameraModel(**GOOD).P.copy()
    P[0, 0] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        CameraModel.from_matrix(P, (1920, 1080))


# --------------------------------------------------------------------------- vanishing points (BrnoCompSpeed form)
@pytest.mark.parametrize("kwargs", [
    dict(focal=2878.13, tilt=0.17874, pan=0.26604, height=10.11908),
    dict(focal=3994.17, tilt=0.15717, pan=0.35346, height=8.071),
    dict(focal=3743.78, tilt=0.11225, pan=-0.07516, height=7.3534),
    dict(focal=2200.0, tilt=0.22, pan=0.15, height=9.5, roll=0.05),
    dict(focal=2200.0, tilt=0.22, pan=-0.3, height=9.5, roll=-0.03, principal_point=(960.5, 540.5)),
])
def test_vanishing_points_round_trip(kwargs):
    cam = CameraModel(image_size=(1920, 1080), **kwargs)
    vps = cam.to_vanishing_points()
    back = CameraModel.from_vanishing_points(vps["vp1"], vps["vp2"], vps["pp"], vps["scale"], (1920, 1080))
    assert back.focal == pytest.approx(cam.focal, rel=1e-9)
    assert back.tilt == pytest.approx(cam.tilt, abs=1e-9)
    assert back.pan == pytest.approx(cam.pan, abs=1e-9)
    assert back.roll == pytest.approx(cam.roll, abs=1e-9)
    assert back.height == pytest.approx(cam.height, rel=1e-9)
    np.testing.assert_allclose(back.P, cam.P, rtol=1e-9, atol=1e-6)


def test_to_vanishing_points_values():
    f, tilt, pan, h = 2500.0, 0.2, 0.25, 9.0
    vps = CameraModel(f, tilt, pan, h, (1920, 1080)).to_vanishing_points()
    np.testing.assert_allclose(vps["vp1"], [960 - f * math.tan(pan) / math.cos(tilt), 540 - f * math.tan(tilt)], atol=1e-9)
    # +x direction: camera coordinates R (1, 0, 0) = (cos pan, -sin tilt sin pan, cos tilt sin pan)
    c = np.array([math.cos(pan), -math.sin(tilt) * math.sin(pan), math.cos(tilt) * math.sin(pan)])
    np.testing.assert_allclose(vps["vp2"], [960 + f * c[0] / c[2], 540 + f * c[1] / c[2]], rtol=1e-12)
    np.testing.assert_allclose(vps["pp"], [960.0, 540.0])
    # BrnoCompSpeed's plane n.X + 10 = 0 (camera at (pp, 0), n = up in camera coordinates = (0, cos tilt, sin tilt))
    assert vps["scale"] == pytest.approx(h / (540.0 * math.cos(tilt) + 10.0), rel=1e-12)
    # BrnoCompSpeed's focal from the two vanishing points
    assert math.sqrt(-np.dot(vps["vp1"] - vps["pp"], vps["vp2"] - vps["pp"])) == pytest.approx(f, rel=1e-12)


def test_to_vanishing_points_pan_zero():
    vps = CameraModel(2500.0, 0.2, 0.0, 9.0, (1920, 1080)).to_vanishing_points()
    assert np.all(np.isfinite(vps["vp1"]))
    np.testing.assert_allclose(vps["vp1"], [960.0, 540.0 - 2500.0 * math.tan(0.2)], atol=1e-9)
    assert not np.all(np.isfinite(vps["vp2"]))
    assert np.isinf(vps["vp2"][0])


def test_from_vanishing_points_rejects_non_orthogonal():
    with pytest.raises(ValueError, match="orthogonal"):
        CameraModel.from_vanishing_points((960, 100), (2000, 100), (960, 540), 0.9, (1920, 1080))
    with pytest.raises(ValueError, match="vp2"):
        CameraModel.from_vanishing_points((960, 100), (math.inf, 100), (960, 540), 0.9, (1920, 1080))
    with pytest.raises(ValueError, match="scale"):
        CameraModel.from_vanishing_points((960, 100), (-5000, 100), (960, 540), -1.0, (1920, 1080))


def _vp_configs(reference_dir=None):
    configs = []
    for kwargs in [dict(focal=2878.13, tilt=0.17874, pan=0.26604, height=10.11908),
                   dict(focal=3384.25, tilt=0.26295, pan=-0.24869, height=8.12649),
                   dict(focal=1142.26, tilt=0.33372, pan=0.14387, height=7.16644)]:
        v = CameraModel(image_size=(1920, 1080), **kwargs).to_vanishing_points()
        configs.append((v["vp1"], v["vp2"], v["pp"], v["scale"]))
    pp = np.array([960.5, 540.5])
    configs.append((pp + (200.0, -800.0), pp + (-4000.0, 300.0), pp, 0.012))  # a strongly rolled camera
    return configs


def _image_pixel_pairs(vp1, vp2):
    """Pairs of pixels in a 1920x1080 image, all well below the horizon through vp1 and vp2."""
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(0, 1919, 40), rng.uniform(0, 1079, 40)])
    a, b = np.asarray(vp1, float), np.asarray(vp2, float)
    # signed side of the horizon line: keep the side of the image bottom centre, with a margin
    side = lambda p: np.cross(b - a, p - a) / np.linalg.norm(b - a)
    ref = np.sign(side(np.array([960.0, 5000.0])))
    pts = pts[ref * side(pts) > 100.0]
    return pts[0::2][:10], pts[1::2][:10]


def _check_brno_distances(vp1, vp2, pp, scale):
    cam = CameraModel.from_vanishing_points(vp1, vp2, pp, scale, (1920, 1080))
    p1, p2 = _image_pixel_pairs(vp1, vp2)
    assert len(p1) >= 5
    ours = np.linalg.norm(cam.backproject(p1, 0.0) - cam.backproject(p2, 0.0), axis=1)
    theirs = np.array([brno_distance(vp1, vp2, pp, scale, a, b) for a, b in zip(p1, p2)])
    np.testing.assert_allclose(ours, theirs, rtol=1e-6)


@pytest.mark.parametrize("index", range(4))
def test_ground_distances_match_brnocompspeed_synthetic(index):
    _check_brno_distances(*_vp_configs()[index])


def test_ground_distances_match_brnocompspeed_reference(brno_session):
    path = brno_session / "system_dubska_optimal_calib.json"
    calib = json.loads(path.read_text())["camera_calibration"]
    _check_brno_distances(calib["vp1"], calib["vp2"], calib["pp"], calib["scale"])


def test_from_vanishing_points_road_direction_is_plus_y():
    pp = np.array([960.5, 540.5])
    vp1, vp2 = pp + (200.0, -800.0), pp + (-4000.0, 300.0)
    cam = CameraModel.from_vanishing_points(vp1, vp2, pp, 0.012, (1920, 1080))
    np.testing.assert_allclose(cam.vanishing_point((0.0, 1.0, 0.0)), vp1, atol=1e-6)
    np.testing.assert_allclose(cam.vanishing_point((1.0, 0.0, 0.0)), vp2, rtol=1e-9)
    h = brno_camera_height(vp1, vp2, pp, 0.012)
    assert cam.height == pytest.approx(h, rel=1e-12)
    np.testing.assert_allclose(cam.center, [0.0, 0.0, h], atol=1e-9)
