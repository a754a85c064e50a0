"""Frame post-processing: the sky gradient behind the rendered geometry."""
import numpy as np

from centerloc3d.geometry import CameraModel
from simgen.frame import add_sky


def test_sky_fills_only_the_empty_pixels_with_the_gradient_above_the_horizon():
    w, h = 64, 48
    cam = CameraModel(focal=60.0, tilt=0.1, pan=0.2, height=8.0, image_size=(w, h))
    a, b, c = cam.horizon()
    horizon_row = -(a * np.arange(w) + c) / b                       # (W,) the horizon in each column
    assert np.all((horizon_row > 2) & (horizon_row < h - 2))
    color = np.full((h, w, 3), 7, dtype=np.uint8)
    alpha = np.zeros((h, w), dtype=bool)
    alpha[:, : w // 2] = True                                      # the left half was drawn
    top, horizon = (0.2, 0.4, 1.0), (0.9, 0.9, 0.8)
    out = add_sky(color, alpha, cam, top, horizon)
    assert out is color and np.all(color[:, : w // 2] == 7)
    rows = np.arange(h)[:, None]
    weight = np.clip((horizon_row[None, :] - rows) / h, 0, 1)[..., None]   # 0 at the horizon, 1 an image height above
    expected = 255 * (np.array(horizon) + weight * (np.array(top) - np.array(horizon)))
    right = np.s_[:, w // 2:]
    assert np.abs(color[right].astype(float) - expected[right]).max() <= 1.0
    below = rows >= np.ceil(horizon_row)[None, :]
    assert np.all(np.abs(color[right][below[right]].astype(float) - 255 * np.array(horizon)) <= 1.0)


def scene_with(**appearance):
    import dataclasses
    from pathlib import Path

    from centerloc3d.config_schema import Range
    from centerloc3d.scene import load_scene

    scene = load_scene(Path(__file__).resolve().parents[2] / "scenes" / "A.yaml")
    ranges = {k: Range(v, v) for k, v in appearance.items()}
    return dataclasses.replace(scene, appearance=dataclasses.replace(scene.appearance, **ranges))


def test_camera_effects_apply_exposure_and_noise_of_the_configured_strength():
    from simgen.frame import camera_effects

    flat = np.full((270, 480, 3), 100, dtype=np.uint8)
    out, quality = camera_effects(flat, scene_with(exposure=1.2, noise_std=0.0, blur=0.0, jpeg_quality=90),
                                  np.random.default_rng(0))
    assert quality == 90 and np.all(out == 120)
    out, _ = camera_effects(flat, scene_with(exposure=1.0, noise_std=6.0, blur=0.0), np.random.default_rng(1))
    diff = out.astype(float) - 100
    assert abs(diff.mean()) < 0.05 and abs(diff.std() - 6.0) < 0.1   # zero-mean noise of std 6 grey levels
