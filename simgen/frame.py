"""One synthetic frame: traffic, world, light, rendering, camera effects and exact labels.

Frame ``i`` of ``(scene, seed)`` depends only on the scene config (and its
plate and road mask files), the seed and ``i``: its random streams are
children of ``SeedSequence([seed, i])``.

With ``background.plate`` only the vehicles are rendered and composited over
the real plate (:mod:`simgen.background`) instead of the synthetic world and
sky; with ``background.road_mask`` the traffic keeps only vehicles on road
pixels (:func:`simgen.traffic.on_road`). Camera effects and labels are the same
in both modes. A plate's ``background.parked`` vehicles are labelled in every
frame and rendered as plain boxes into the depth and instance passes only
(:func:`hide_plate_objects` lets the plate show them); the edge pixels of a
traffic vehicle in front of one blend with the box's flat colour, and with
``appearance.shadows`` the boxes cast the renderer's shadows too. Its
``background.occluders`` (a guard rail, a pole) are such boxes too, never
labelled: a vehicle behind one is hidden there by the plate's own pixels of
it; in a scene with occluders a vehicle's ground shadow
(``appearance.contact_shadow`` / ``sun_shadow``) darkens the plate only where
no plate object (an occluder or a parked vehicle) stands in front of the
ground (scenes without occluders render as they always did).
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from centerloc3d.geometry import CameraModel
from centerloc3d.io.svld3d import Annotation
from centerloc3d.scene import SceneConfig

from .background import composite, occluder_boxes, scene_background
from .labels import label_vehicles
from .shadows import darken, ground_shadow_mask, sun_direction
from .traffic import parked_vehicles, sample_traffic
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
    index: int | None = None  # the frame's index in (scene, seed)


def frame_streams(seed: int, index: int) -> dict[str, np.random.Generator]:
    """Independent random streams of one frame (traffic, meshes, world, look, ground).

    ``ground`` (sky light and shadow strengths) came last: a child's stream
    depends only on its index, so the first four are those of earlier versions.
    """
    children = np.random.SeedSequence([int(seed), int(index)]).spawn(5)
    return dict(zip(("traffic", "meshes", "world", "look", "ground"), (np.random.default_rng(c) for c in children)))


def image_id(scene: SceneConfig, index: int) -> str:
    return f"{scene.name}_{index:06d}"


def sample_light(scene: SceneConfig, rng) -> dict:
    a = scene.appearance
    return {"sun_elevation": a.sun_elevation.sample(rng), "sun_azimuth": a.sun_azimuth.sample(rng),
            "sun_intensity": a.sun_intensity.sample(rng), "ambient": a.ambient.sample(rng)}


_SKY_CACHE: dict = {}


def sky_levels(camera: CameraModel, rows: int) -> np.ndarray:
    """``(rows, W, 3)`` uint8 sky blend weight of the top ``rows`` rows in 1/255: 0 at and below the horizon,
    255 an image height above it (the same in the three channels).

    Cached per camera and row count (a worker renders one camera).
    """
    key = (camera.P.tobytes(), camera.image_size, rows)
    if key not in _SKY_CACHE:
        if len(_SKY_CACHE) > 8:
            _SKY_CACHE.clear()
        w, h = camera.image_size
        a, b, c = camera.horizon()
        cols = np.arange(w, dtype=np.float64)[None, :]
        horizon_row = -(a * cols + c) / b if abs(b) > 1e-9 else np.full_like(cols, float(h))
        r = np.arange(rows, dtype=np.float64)[:, None]
        level = np.round(255 * np.clip((horizon_row - r) / h, 0.0, 1.0)).astype(np.uint8)
        _SKY_CACHE[key] = np.repeat(level[..., None], 3, axis=2)
    return _SKY_CACHE[key]


def add_sky(color: np.ndarray, alpha: np.ndarray, camera: CameraModel, top, horizon) -> np.ndarray:
    """Fill the pixels where nothing was drawn (uint8 RGB ``color``, in place) with a vertical sky gradient
    from the ``horizon`` colour to the ``top`` colour (rgb in [0, 1]) an image height above the horizon."""
    empty_rows = np.flatnonzero(~alpha.all(axis=1))
    if len(empty_rows) == 0:
        return color
    n = int(empty_rows[-1]) + 1
    lo, hi = np.asarray(horizon, dtype=np.float64) * 255, np.asarray(top, dtype=np.float64) * 255
    lut = np.clip(np.round(lo + np.arange(256)[:, None] / 255.0 * (hi - lo)), 0, 255).astype(np.uint8)  # (256, 3)
    sky = cv2.LUT(sky_levels(camera, n), lut.reshape(256, 1, 3))
    np.copyto(color[:n], sky, where=~alpha[:n, :, None])
    return color


_NOISE_BANK: dict = {}
_NOISE_SLACK = 1 << 16
_NOISE_ZERO, _NOISE_UNIT = 128, 16  # bank value = 128 + 16 z for a standard normal z, clipped to 0..255 (+- 8 sigma)


_NOISE_LOCK = threading.Lock()


def noise_bank(size: int) -> np.ndarray:
    """A fixed bank of ``size + 65536`` standard normal values as uint8 ``128 + 16 z`` (made once per process)."""
    with _NOISE_LOCK:  # one build, also when prepare_noise_bank's thread is still at it
        if size not in _NOISE_BANK:
            g = np.random.default_rng(20221130)
            _NOISE_BANK.clear()
            z = g.standard_normal(size + _NOISE_SLACK, dtype=np.float32)
            z *= _NOISE_UNIT  # in place: a 1080p bank is 6 M values
            z += _NOISE_ZERO + 0.5
            np.clip(z, 0.0, 255.5, out=z)
            _NOISE_BANK[size] = z.astype(np.uint8)  # truncation of x + 0.5: rounding
        return _NOISE_BANK[size]


def prepare_noise_bank(size: int) -> threading.Thread:
    """Start building :func:`noise_bank` ``(size)`` in a background thread (NumPy releases the GIL while it
    fills and converts the arrays): a worker's start-up overlaps it with creating the renderer and drawing
    the first frame. The bank is the same as one built in place."""
    thread = threading.Thread(target=noise_bank, args=(int(size),), name="simgen-noise-bank", daemon=True)
    thread.start()
    return thread


_SCRATCH = threading.local()


def scratch(shape, name: str) -> np.ndarray:
    """A uint8 buffer of ``shape`` reused by every frame of the calling thread, one per ``name`` (fresh 1080p
    arrays cost more in page faults than the work that fills them)."""
    buffers = _SCRATCH.__dict__.setdefault("buffers", {})
    buf = buffers.get(name)
    if buf is None or buf.shape != tuple(shape):
        buf = buffers[name] = np.empty(shape, dtype=np.uint8)
    return buf


def camera_effects(image: np.ndarray, scene: SceneConfig, rng, out: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Exposure, blur and sensor noise on a uint8 image; returns the result and the JPEG quality to encode it with.

    Args:
        image: ``(H, W, 3)`` uint8.
        scene: its ``appearance`` ranges are sampled with ``rng``.
        out: where the result goes (``image`` itself is allowed); None: a new array.

    Sensor noise is Gaussian, read from a fixed bank at an offset drawn from
    ``rng`` (generating millions of normal values per frame would cost more
    than the rendering of the frame's vehicles); the bank is uint8 so that
    exposure and noise are one saturating uint8 pass.
    """
    a = scene.appearance
    exposure = a.exposure.sample(rng)
    sigma = a.blur.sample(rng)
    noise_std = a.noise_std.sample(rng)
    offset = int(rng.integers(_NOISE_SLACK))
    out = np.empty_like(image) if out is None else out
    # up to sigma 0.8 a 3x3 kernel (the taps OpenCV's 5x5 adds hold < 2 % of the weight), else OpenCV's size
    ksize = (3, 3) if sigma <= 0.8 else (0, 0)
    img = cv2.GaussianBlur(image, ksize, sigma, dst=scratch(image.shape, "blur")) if sigma > 0.05 else image
    if noise_std > 0:  # exposure and noise in one saturating pass (blur and exposure commute)
        noise = noise_bank(img.size)[offset:offset + img.size].reshape(img.shape)
        gain = noise_std / _NOISE_UNIT
        img = cv2.addWeighted(img, exposure, noise, gain, -_NOISE_ZERO * gain, dst=out)
    else:
        img = cv2.convertScaleAbs(img, alpha=exposure, dst=out)
    quality = int(round(a.jpeg_quality.sample(rng)))
    return img, quality


def hide_plate_objects(color: np.ndarray, coverage: np.ndarray, instances: np.ndarray, first_id: int) -> None:
    """Let the plate show through where its own objects (parked vehicles, occluders: instance ids ``>= first_id``)
    were rendered: their pixels and the 1-pixel fringe around them that holds no other vehicle get ``color`` 0 and
    ``coverage`` 0 (in place). A traffic vehicle in front of one keeps its pixels (it hides it); one behind it is
    hidden, since the object's box won the depth test there."""
    mask = instances >= first_id
    if not mask.any():
        return
    fringe = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ((instances == 0) | mask)
    color[fringe] = 0
    coverage[fringe] = 0


def make_frame(scene: SceneConfig, camera: CameraModel, seed: int, index: int, renderer) -> Frame:
    """Render frame ``index`` of ``(scene, seed)`` with ``renderer`` (:class:`simgen.render.Renderer`).

    Traffic -> world (empty with a plate) -> render -> sky, or composite over
    the plate -> camera effects; labels come from the analytic projection.
    """
    from vehicle_meshes import pose_matrix, vehicle_parts
    from vehicle_meshes.builders import box_parts

    t0 = time.perf_counter()
    rng = frame_streams(seed, index)
    background = scene_background(scene, camera.image_size)
    plate = None if background is None else background.plate
    road_mask = None if background is None else background.road_mask
    vehicles = sample_traffic(scene, camera, rng["traffic"], road_mask=road_mask)
    parked = parked_vehicles(scene) if plate is not None else []
    _, _, y0, y1 = scene.region_bounds(camera)
    world = build_world(scene, (y0, y1), rng["world"], plate=plate is not None)
    placed = []
    for veh in vehicles:
        parts = vehicle_parts(veh.type, veh.dims, scene.traffic.style, rng["meshes"])
        placed.append((parts, pose_matrix(veh.center, veh.dims, veh.yaw)))
    occluders = occluder_boxes(scene) if plate is not None else []
    # the plate's own objects, depth and instances only (the plate shows them, see hide_plate_objects): the parked
    # vehicles (labelled), then the occluders (never labelled: instance ids after every label's)
    for center, dims, yaw in [(v.center, v.dims, v.yaw) for v in parked] + [(c, d, 0.0) for c, d in occluders]:
        placed.append((box_parts(dims, np.random.default_rng(0)), pose_matrix(center, dims, yaw)))
    light = sample_light(scene, rng["look"])
    a = scene.appearance
    light["sky"], light["sheen"] = a.sky_light.sample(rng["ground"]), a.sky_sheen
    contact, sun = a.contact_shadow.sample(rng["ground"]), a.sun_shadow.sample(rng["ground"])
    t1 = time.perf_counter()
    out = renderer.render(camera, world, placed, light, shadows=a.shadows)
    t2 = time.perf_counter()
    labels = label_vehicles(camera, vehicles + parked, out.instances)
    t3 = time.perf_counter()
    shadow = None
    if vehicles and (contact > 0 or sun > 0):
        boxes = np.array([[*v.center, *v.dims, v.yaw] for v in vehicles])
        shadow = ground_shadow_mask(camera, boxes, contact, sun, sun_direction(light))
    if plate is None:
        color = add_sky(out.color, out.alpha, camera, world.sky_top, world.sky_horizon)  # the frame owns out.color
        if shadow is not None:  # on the rendered ground only, never on a vehicle
            shadow[out.instances > 0] = 0.0
            color = darken(color, shadow)
    else:
        coverage = out.coverage if out.coverage is not None else np.where(out.alpha, 255, 0).astype(np.uint8)
        if parked or occluders:
            hide_plate_objects(out.color, coverage, out.instances, first_id=len(vehicles) + 1)
        if occluders and shadow is not None:  # a ground shadow lies on the road, not on what stands in front of it
            shadow[out.instances > len(vehicles)] = 0.0
        color = composite(darken(plate, shadow), out.color, coverage)
    image, quality = camera_effects(color, scene, rng["look"], out=color)
    t4 = time.perf_counter()
    iid = image_id(scene, index)
    w, h = camera.image_size
    annotation = Annotation(filename=f"JPEGImages/{iid}.jpg", calibfile=f"Calib/{scene.name}.xml",
                            size=(w, h, 3), objects=labels)
    instances = np.asarray(out.instances, dtype=np.uint16)
    if occluders:  # the mask holds labelled objects only
        instances[instances > len(labels)] = 0
    return Frame(image_id=iid, image=image, jpeg_quality=quality, annotation=annotation,
                 instances=instances, index=int(index),
                 timings={"scene": t1 - t0, "render": t2 - t1, "labels": t3 - t2, "effects": t4 - t3})
