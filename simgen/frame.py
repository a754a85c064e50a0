"""One synthetic frame: traffic, world, light, rendering, camera effects and exact labels.

Frame ``i`` of ``(scene, seed)`` depends only on the scene config, the seed
and ``i``: its random streams are children of ``SeedSequence([seed, i])``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from centerloc3d.geometry import CameraModel
from centerloc3d.io.svld3d import Annotation
from centerloc3d.scene import SceneConfig

from .labels import label_vehicles
from .traffic import sample_traffic
from .world import build_world


@dataclass
class Frame:
    """A rendered frame: ``image (H, W, 3)`` uint8 RGB after camera effects, ``instances (H, W)`` uint16."""

    image_id: str
    image: np.ndarray
    jpeg_quality: int
    annotation: Annotation
    instances: np.ndarray
    timings: dict = field(default_factory=dict)


def frame_streams(seed: int, index: int) -> dict[str, np.random.Generator]:
    """Independent random streams of one frame (traffic, meshes, world, look)."""
    children = np.random.SeedSequence([int(seed), int(index)]).spawn(4)
    return dict(zip(("traffic", "meshes", "world", "look"), (np.random.default_rng(c) for c in children)))


def image_id(scene: SceneConfig, index: int) -> str:
    return f"{scene.name}_{index:06d}"


def sample_light(scene: SceneConfig, rng) -> dict:
    a = scene.appearance
    return {"sun_elevation": a.sun_elevation.sample(rng), "sun_azimuth": a.sun_azimuth.sample(rng),
            "sun_intensity": a.sun_intensity.sample(rng), "ambient": a.ambient.sample(rng)}


def sky_weights(camera: CameraModel, rows: int) -> np.ndarray:
    """``(rows, W, 1)`` float32 sky blend weight of the top ``rows`` rows: 0 at and below the horizon, 1 an image height above."""
    w, h = camera.image_size
    a, b, c = camera.horizon()
    cols = np.arange(w, dtype=np.float64)[None, :]
    horizon_row = -(a * cols + c) / b if abs(b) > 1e-9 else np.full_like(cols, float(h))
    r = np.arange(rows, dtype=np.float64)[:, None]
    return np.clip((horizon_row - r) / h, 0.0, 1.0).astype(np.float32)[..., None]


def add_sky(color: np.ndarray, alpha: np.ndarray, camera: CameraModel, top, horizon) -> np.ndarray:
    """Fill the pixels where nothing was drawn (uint8 RGB ``color``, in place) with a vertical sky gradient."""
    empty_rows = np.flatnonzero(~alpha.all(axis=1))
    if len(empty_rows) == 0:
        return color
    n = int(empty_rows[-1]) + 1
    t = sky_weights(camera, n)
    empty = ~alpha[:n]
    sky = (1.0 - t) * (np.asarray(horizon, dtype=np.float32) * 255) + t * (np.asarray(top, dtype=np.float32) * 255)
    color[:n][empty] = np.clip(sky[empty], 0, 255).astype(np.uint8)
    return color


def camera_effects(image: np.ndarray, scene: SceneConfig, rng) -> tuple[np.ndarray, int]:
    """Exposure, blur and sensor noise on a uint8 image; returns it and the JPEG quality to encode it with.

    The noise comes from OpenCV's generator seeded from ``rng`` (fast and deterministic per frame).
    """
    a = scene.appearance
    img = cv2.convertScaleAbs(image, alpha=a.exposure.sample(rng))
    sigma = a.blur.sample(rng)
    if sigma > 0.05:
        img = cv2.GaussianBlur(img, (0, 0), sigma)
    noise_std = a.noise_std.sample(rng)
    noise_seed = int(rng.integers(2**31 - 1))
    if noise_std > 0:
        cv2.setRNGSeed(noise_seed)
        noise = np.empty(img.shape, dtype=np.int16)
        cv2.randn(noise, 0.0, noise_std)
        img = cv2.add(img, noise, dtype=cv2.CV_8U)
    quality = int(round(a.jpeg_quality.sample(rng)))
    return img, quality


def make_frame(scene: SceneConfig, camera: CameraModel, seed: int, index: int, renderer) -> Frame:
    """Render frame ``index`` of ``(scene, seed)`` with ``renderer`` (:class:`simgen.render.Renderer`)."""
    from vehicle_meshes import vehicle_parts

    t0 = time.perf_counter()
    rng = frame_streams(seed, index)
    vehicles = sample_traffic(scene, camera, rng["traffic"])
    _, _, y0, y1 = scene.region_bounds(camera)
    world = build_world(scene, (y0, y1), rng["world"])
    placed = []
    for veh in vehicles:
        parts = vehicle_parts(veh.type, veh.dims, scene.traffic.style, rng["meshes"])
        c, s = np.cos(veh.yaw), np.sin(veh.yaw)
        pose = np.array([[c, -s, 0, veh.center[0]], [s, c, 0, veh.center[1]], [0, 0, 1, 0.0], [0, 0, 0, 1]])
        placed.append((parts, pose))
    light = sample_light(scene, rng["look"])
    t1 = time.perf_counter()
    out = renderer.render(camera, world, placed, light, shadows=scene.appearance.shadows)
    t2 = time.perf_counter()
    labels = label_vehicles(camera, vehicles, out.instances)
    t3 = time.perf_counter()
    color = add_sky(out.color.copy(), out.alpha, camera, world.sky_top, world.sky_horizon)
    image, quality = camera_effects(color, scene, rng["look"])
    t4 = time.perf_counter()
    iid = image_id(scene, index)
    w, h = camera.image_size
    annotation = Annotation(filename=f"JPEGImages/{iid}.jpg", calibfile=f"Calib/{scene.name}.xml",
                            size=(w, h, 3), objects=labels)
    return Frame(image_id=iid, image=image, jpeg_quality=quality, annotation=annotation,
                 instances=out.instances.astype(np.uint16),
                 timings={"scene": t1 - t0, "render": t2 - t1, "labels": t3 - t2, "effects": t4 - t3})
