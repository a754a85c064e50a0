"""Vehicle shadows on the ground (simgen.shadows), the sky light, and rendering at a scale (camera.render_scale)."""
import dataclasses

import cv2
import numpy as np
import pytest

from centerloc3d.config_schema import Range
from centerloc3d.geometry import CameraModel
from simgen.shadows import darken, ground_shadow_mask, sun_direction, sun_shadow_polygons

CAM = CameraModel(focal=720.0, tilt=0.25, pan=0.1, height=8.0, image_size=(480, 270))


def test_sun_shadow_reaches_h_over_tan_elevation_away_from_the_sun():
    box = np.array([[5.0, 30.0, 0.75, 4.0, 2.0, 1.5, 0.0]])  # x, y, z, l, w, h, yaw (heading +y)
    to_sun = sun_direction({"sun_elevation": 45.0, "sun_azimuth": 90.0})  # from +x, 45 degrees up
    assert np.allclose(to_sun, [np.sqrt(0.5), 0.0, np.sqrt(0.5)])
    (polygon,) = sun_shadow_polygons(box, to_sun)
    # footprint x in [4, 6], y in [28, 32]; the top (h = 1.5 m) lands 1.5 m toward -x: shadow x in [2.5, 6]
    assert np.isclose(polygon[:, 0].min(), 2.5) and np.isclose(polygon[:, 0].max(), 6.0)
    assert np.isclose(polygon[:, 1].min(), 28.0) and np.isclose(polygon[:, 1].max(), 32.0)
    with pytest.raises(ValueError, match="above the horizon"):
        sun_shadow_polygons(box, np.array([1.0, 0.0, 0.0]))


def test_contact_shadow_darkens_under_the_vehicle_only():
    box = np.array([[5.0, 30.0, 0.75, 4.4, 1.8, 1.5, 0.0]])
    mask = ground_shadow_mask(CAM, box, contact=0.6)
    u, v = np.rint(CAM.project([[5.0, 30.0, 0.0]])[0]).astype(int)
    assert mask.shape == (270, 480) and mask.dtype == np.float32
    assert np.isclose(mask[v, u], 0.6, atol=0.01)  # inside the footprint: the full strength
    far = np.rint(CAM.project([[5.0, 40.0, 0.0]])[0]).astype(int)  # 10 m further: untouched
    assert mask[far[1], far[0]] == 0.0
    assert mask.max() <= 0.6 + 1e-6
    assert ground_shadow_mask(CAM, box, contact=0.0) is None and ground_shadow_mask(CAM, np.zeros((0, 7)), 0.5) is None


def test_darken_scales_by_one_minus_the_mask_and_keeps_the_rest_exactly():
    image = np.full((10, 12, 3), 200, dtype=np.uint8)
    mask = np.zeros((10, 12), dtype=np.float32)
    mask[3:5, 4:8] = 0.25
    out = darken(image, mask)
    assert np.all(out[3:5, 4:8] == 150) and out.sum() - 150 * 24 == 200 * (360 - 24) and np.all(image == 200)
    assert darken(image, None) is image


def _scene(tmp_path, small_scene_yaml, **appearance):
    from centerloc3d.scene import load_scene

    path = tmp_path / "s.yaml"
    path.write_text(small_scene_yaml("shadow", traffic="{vehicles: [5, 8], style: detailed}"))
    scene = load_scene(path)
    ranges = {k: Range(v, v) for k, v in appearance.items()}
    return dataclasses.replace(scene, appearance=dataclasses.replace(scene.appearance, noise_std=Range(0, 0),
                                                                     blur=Range(0, 0), **ranges))


def test_shadows_darken_the_road_but_change_neither_labels_nor_masks(tmp_path, small_scene_yaml):
    from simgen.frame import make_frame
    from simgen.render import Renderer

    plain = _scene(tmp_path, small_scene_yaml)
    shaded = _scene(tmp_path, small_scene_yaml, contact_shadow=0.7)
    cam = plain.camera_model()
    with Renderer(cam.image_size) as renderer:
        a, b = make_frame(plain, cam, 0, 3, renderer), make_frame(shaded, cam, 0, 3, renderer)
    assert len(a.annotation.objects) >= 3
    for oa, ob in zip(a.annotation.objects, b.annotation.objects):
        assert np.array_equal(oa.vertex2d, ob.vertex2d) and np.array_equal(oa.vertex3d, ob.vertex3d)
    assert np.array_equal(a.instances, b.instances)
    diff = a.image.astype(int) - b.image.astype(int)
    assert np.all(diff[a.instances > 0] == 0)  # vehicles are not shaded by their own shadow
    assert diff.min() >= 0 and diff.sum() > 0  # the shadow only darkens
    # under each vehicle's centre (the ground there is hidden by the body) the darkening grows toward it: on the
    # ground next to the vehicle's bottom edge the pixels darken by tens of grey levels
    assert np.percentile(diff[diff > 0], 90) > 20


def test_sky_light_brightens_roofs_more_than_sides(tmp_path, small_scene_yaml):
    from simgen.frame import make_frame
    from simgen.render import Renderer

    dark = _scene(tmp_path, small_scene_yaml, sun_intensity=0.0, ambient=0.3, sky_light=0.0)
    lit = _scene(tmp_path, small_scene_yaml, sun_intensity=0.0, ambient=0.3, sky_light=0.4)
    cam = dark.camera_model()
    with Renderer(cam.image_size) as renderer:
        a, b = make_frame(dark, cam, 0, 1, renderer), make_frame(lit, cam, 0, 1, renderer)
    vehicles = a.instances > 0
    gain = b.image[vehicles].astype(float).sum(-1) / np.maximum(a.image[vehicles].astype(float).sum(-1), 1)
    # shade 0.3 -> 0.3 + 0.4 (1 + n_z) / 2: x(1 + 1.33 (1 + n_z) / 2), 1.67 on sides, 2.33 on roofs (before clipping)
    assert np.percentile(gain, 95) > 2.0 and 1.5 < np.median(gain) < 2.4


def test_glossy_paint_mirrors_the_overcast_sky_on_its_upward_faces_only(tmp_path, small_scene_yaml):
    """Clear coat under an overcast sky (appearance.sky_sheen): + 0.6 x sky x n_z on the paint of 'detailed'
    vehicles, whatever its colour; glass, tyres, trim and the sides stay as they were; labels and masks do not change."""
    from simgen.frame import make_frame
    from simgen.render import Renderer

    matte_scene = _scene(tmp_path, small_scene_yaml, sun_intensity=0.0, ambient=0.3, sky_light=0.4)
    scene = dataclasses.replace(matte_scene, appearance=dataclasses.replace(matte_scene.appearance, sky_sheen=0.6))
    cam = scene.camera_model()
    with Renderer(cam.image_size) as renderer:
        glossy = make_frame(scene, cam, 0, 1, renderer)
        matte = make_frame(matte_scene, cam, 0, 1, renderer)
    assert np.array_equal(glossy.instances, matte.instances)
    for a, b in zip(glossy.annotation.objects, matte.annotation.objects):
        assert np.array_equal(a.vertex2d, b.vertex2d)
    diff = glossy.image.astype(int) - matte.image.astype(int)
    vehicles = glossy.instances > 0
    edges = cv2.dilate(vehicles.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0  # + the pixels multisampling blends
    assert np.all(diff[~edges] == 0) and diff.min() >= 0 and diff[vehicles].sum() > 0  # it only adds, on vehicles
    added = diff[vehicles].max(-1)
    # a roof (n_z = 1) gains 0.6 x 0.4 = 0.24 of white, 61 grey levels, unless its colour already clips at white
    assert 55 <= np.percentile(added, 99) <= 64
    assert np.mean(added == 0) > 0.3  # sides, glass, lamps, wheels and white paint that clips stay the same


def test_scaled_camera_maps_pixel_centres_like_an_area_resize():
    pts = np.array([[3.0, 25.0, 0.0], [-4.0, 60.0, 1.5], [10.0, 40.0, 0.7]])
    for cam in (CAM, CameraModel.from_matrix(CAM.P, CAM.image_size).transformed(np.array([[1, 0.01, 3], [0, 1, -2], [0, 0, 1.0]]))):
        half = cam.scaled(0.5)
        assert half.image_size == (240, 135)
        assert np.allclose(half.project(pts), 0.5 * (cam.project(pts) + 0.5) - 0.5, atol=1e-9)
    assert CAM.scaled(0.5).has_parameters and np.isclose(CAM.scaled(0.5).focal, 360.0)
    with pytest.raises(ValueError, match="scale"):
        CAM.scaled(0.0)


def test_render_scale_renders_the_same_traffic_at_half_size(tmp_path, small_scene_yaml):
    from centerloc3d.scene import load_scene
    from simgen.frame import make_frame
    from simgen.render import Renderer

    text = small_scene_yaml("scaled", width=640)
    full_path, half_path = tmp_path / "full.yaml", tmp_path / "half.yaml"
    full_path.write_text(text)
    half_path.write_text(text.replace("image_size: [640, 360]}", "image_size: [640, 360], render_scale: 0.5}"))
    full, half = load_scene(full_path), load_scene(half_path)
    cf, ch = full.camera_model(), half.camera_model()
    assert ch.image_size == (320, 180) and half.source_camera_model().image_size == (640, 360)
    with Renderer(cf.image_size) as r1:  # one offscreen context at a time (EGL)
        a = make_frame(full, cf, 0, 2, r1)
    with Renderer(ch.image_size) as r2:
        b = make_frame(half, ch, 0, 2, r2)
    assert b.image.shape == (180, 320, 3) and len(a.annotation.objects) == len(b.annotation.objects) > 0
    for oa, ob in zip(a.annotation.objects, b.annotation.objects):
        assert np.allclose(ob.vertex3d, oa.vertex3d)
        assert np.allclose(ob.vertex2d, 0.5 * (oa.vertex2d + 0.5) - 0.5, atol=1e-6)
