"""One synthetic frame: traffic, world, light, rendering, camera effects and exact labels.

Frame ``i`` of ``(scene, seed)`` depends only on the scene config (and its
plate and road mask files), the seed and ``i``: its random streams are
children of ``SeedSequence([seed, i])``.

With ``background.plate`` only the vehicles are rendered and composited over
the real plate (:mod:`simgen.background`) instead of the synthetic world and
sky; with ``background.road_mask`` the traffic keeps only vehicles on road
pixels (:func:`simgen.traffic.on_road`). Camera effects and labels are the same
in both modes.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from centerloc3d.geometry import CameraModel
from centerloc3d.io.svld3d import Annotation
from centerloc3d.scene import SceneConfig

from .background import composite, scene_background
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


_SKY_CACHE: dict = {}


def sky_weights(camera: CameraModel, rows: int) -> np.ndarray:
    """``(rows, W, 1)`` float32 sky blend weight of the top ``rows`` rows: 0 at and below the horizon, 1 an image height above.

    Cached per camera and row count (a worker renders one camera).
    """
    key = (camera.P.tobytes(), camera.image_size, rows)
    if key not in _SKY_CACHE:
        if len(_SKY_CACHE) > 8:
            _SKY_CACHE.clear()
        _SKY_CACHE[key] = _sky_weights(camera, rows)
    return _SKY_CACHE[key]


def _sky_weights(camera: CameraModel, rows: int) -> np.ndarray:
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
    empty = ~alpha[:n]
    t = sky_weights(camera, n)[empty]  # (K, 1) for the K empty pixels only
    lo, hi = np.asarray(horizon, dtype=np.float32) * 255, np.asarray(top, dtype=np.float32) * 255
    color[:n][empty] = np.clip(lo + t * (hi - lo), 0, 255).astype(np.uint8)
    return color


_NOISE_BANK: dict = {}
_NOISE_SLACK = 1 << 16


def noise_bank(size: int) -> np.ndarray:
    """A fixed bank of ``size + 65536`` standard normal values as int16 in units of 1/16 (made once per process)."""
    if size not in _NOISE_BANK:
        g = np.random.default_rng(20221130)
        _NOISE_BANK.clear()
        _NOISE_BANK[size] = np.round(16 * g.standard_normal(size + _NOISE_SLACK, dtype=np.float32)).astype(np.int16)
    return _NOISE_BANK[size]


def camera_effects(image: np.ndarray, scene: SceneConfig, rng) -> tuple[np.ndarray, int]:
    """Exposure, blur and sensor noise on a uint8 image; returns it and the JPEG quality to encode it with.

    Sensor noise is Gaussian, read from a fixed bank at an offset drawn from
    ``rng`` (generating millions of normal values per frame would cost more
    than the rendering of the frame's vehicles).
    """
    a = scene.appearance
    exposure = a.exposure.sample(rng)
    sigma = a.blur.sample(rng)
    noise_std = a.noise_std.sample(rng)
    offset = int(rng.integers(_NOISE_SLACK))
    img = cv2.GaussianBlur(image, (0, 0), sigma) if sigma > 0.05 else image
    if noise_std > 0:  # exposure and noise in one saturating pass (blur and exposure commute)
        noise = noise_bank(img.size)[offset:offset + img.size].reshape(img.shape)
        img = cv2.addWeighted(img, exposure, noise, noise_std / 16.0, 0.0, dtype=cv2.CV_8U)
    else:
        img = cv2.convertScaleAbs(img, alpha=exposure)
    quality = int(round(a.jpeg_quality.sample(rng)))
    return img, quality


def make_frame(scene: SceneConfig, camera: CameraModel, seed: int, index: int, renderer) -> Frame:
    """Render frame ``index`` of ``(scene, seed)`` with ``renderer`` (:class:`simgen.render.Renderer`).

    Traffic -> world (empty with a plate) -> render -> sky, or composite over
    the plate -> camera effects; labels come from the analytic projection.
    """
    from vehicle_meshes import vehicle_parts

    t0 = time.perf_counter()
    rng = frame_streams(seed, index)
    background = scene_background(scene, camera.image_size)
    plate = None if background is None else background.plate
    road_mask = None if background is None else background.road_mask
    vehicles = sample_traffic(scene, camera, rng["traffic"], road_mask=road_mask)
    _, _, y0, y1 = scene.region_bounds(camera)
    world = build_world(scene, (y0, y1), rng["world"], plate=plate is not None)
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
    if plate is None:
        color = add_sky(out.color.copy(), out.alpha, camera, world.sky_top, world.sky_horizon)
    else:
        coverage = out.coverage if out.coverage is not None else np.where(out.alpha, 255, 0).astype(np.uint8)
        color = composite(plate, out.color, coverage)
    image, quality = camera_effects(color, scene, rng["look"])
    t4 = time.perf_counter()
    iid = image_id(scene, index)
    w, h = camera.image_size
    annotation = Annotation(filename=f"JPEGImages/{iid}.jpg", calibfile=f"Calib/{scene.name}.xml",
                            size=(w, h, 3), objects=labels)
    return Frame(image_id=iid, image=image, jpeg_quality=quality, annotation=annotation,
                 instances=out.instances.astype(np.uint16),
                 timings={"scene": t1 - t0, "render": t2 - t1, "labels": t3 - t2, "effects": t4 - t3})
